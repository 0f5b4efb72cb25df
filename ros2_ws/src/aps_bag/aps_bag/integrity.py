"""Structural check of an MCAP file before any MCAP reader decodes it.

The ``mcap`` library trusts the lengths and sizes a file claims: a chunk that says it holds
2^60 bytes is a MemoryError, a 49 KB zstd chunk of zeros decompresses to 1.5 GiB, and a
reader that seeks (summary, chunk indexes) may ask for any length. :func:`check_mcap` walks
the file's records once, with every length checked against what is left of the file, and
for each chunk:

* the claimed decompressed size is at most :data:`MAX_CHUNK_BYTES`, and all chunks together
  at most :data:`MAX_EXPANSION` times the file's size (plus one chunk): refused *before*
  anything is allocated (zstd and lz4 frame headers are checked too, since
  ``zstandard.decompress`` trusts the frame's own size);
* it is decompressed with an output bound, its size must equal the claim and its CRC-32 the
  stored ``uncompressed_crc`` (0 = not stored, as the spec allows);
* the records inside it fit in it.

A mismatch is a :class:`BagError` naming the file, the record's byte offset and what is
wrong: a corrupt bag is reported, never silently decoded. A file that simply ends early
(a writer killed: no trailing magic) is not an error: the walk stops at the first record
that does not fit, and :attr:`Layout.truncated_at` says where.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
#: Largest decompressed chunk accepted (bytes). Our writer closes chunks at 64 KiB, rosbag2's
#: MCAP plugin at about 768 KiB by default; 64 MiB leaves room for any real recorder.
MAX_CHUNK_BYTES = 64 * 2**20
#: All chunks of a file together may decompress to at most this many times the file's size
#: (plus one chunk): CDR message data compresses by far less; a compression bomb by far more.
MAX_EXPANSION = 100
OP_NAMES = {0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message",
            0x06: "Chunk", 0x07: "MessageIndex", 0x08: "ChunkIndex", 0x09: "Attachment",
            0x0A: "AttachmentIndex", 0x0B: "Statistics", 0x0C: "Metadata",
            0x0D: "MetadataIndex", 0x0E: "SummaryOffset", 0x0F: "DataEnd"}
OP_CHUNK, OP_FOOTER, OP_MESSAGE = 0x06, 0x02, 0x05
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_RECORD_HEAD = struct.Struct("<BQ")
MESSAGE_MIN = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time


class McapCorrupt(ValueError):
    """The file is damaged or hostile; ``str()`` is one line with the byte offset."""


@dataclass
class Layout:
    """What the walk found: chunk offsets -> record length, where a cut file ends."""

    size: int
    chunks: dict[int, int] = field(default_factory=dict)
    footer_at: int | None = None
    truncated_at: int | None = None
    decompressed_bytes: int = 0


def _decompress(compression: str, data: bytes, size: int, where: str) -> bytes:
    """``data`` decompressed, never more than ``size + 1`` bytes produced."""
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            declared = zstandard.frame_content_size(data)
        except zstandard.ZstdError:
            raise McapCorrupt(f"{where}: not a zstd frame") from None
        if declared > size:
            raise McapCorrupt(f"{where}: zstd frame declares {declared} bytes, the chunk "
                              f"{size}")
        try:
            reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data),
                                                                 read_across_frames=True)
            return reader.read(size + 1)
        except zstandard.ZstdError as exc:
            raise McapCorrupt(f"{where}: zstd data do not decompress ({exc})") from None
    if compression == "lz4":
        import lz4.frame

        try:
            declared = lz4.frame.get_frame_info(data).get("content_size", 0)
            if declared > size:
                raise McapCorrupt(f"{where}: lz4 frame declares {declared} bytes, the chunk "
                                  f"{size}")
            return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise McapCorrupt(f"{where}: lz4 data do not decompress ({exc})") from None
    raise McapCorrupt(f"{where}: unsupported compression {compression[:20]!r}")


def _check_records(data: bytes, where: str) -> None:
    """The records inside a decompressed chunk fit in it."""
    pos = 0
    while pos < len(data):
        if len(data) - pos < _RECORD_HEAD.size:
            raise McapCorrupt(f"{where}: a record header is cut at chunk byte {pos}")
        op, length = _RECORD_HEAD.unpack_from(data, pos)
        if length > len(data) - pos - _RECORD_HEAD.size:
            raise McapCorrupt(f"{where}: the {OP_NAMES.get(op, f'opcode {op:#x}')} record at "
                              f"chunk byte {pos} claims {length} bytes, beyond the chunk")
        if op == OP_MESSAGE and length < MESSAGE_MIN:
            raise McapCorrupt(f"{where}: the Message record at chunk byte {pos} is "
                              f"{length} bytes, shorter than its fixed fields")
        pos += _RECORD_HEAD.size + length


def _check_chunk(body: bytes, offset: int, budget: int) -> int:
    """Check one chunk record's body; returns its decompressed size."""
    where = f"chunk at byte {offset}"
    if len(body) < _CHUNK_HEAD.size:
        raise McapCorrupt(f"{where}: record too short for a chunk header")
    _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(body)
    pos = _CHUNK_HEAD.size
    if size > MAX_CHUNK_BYTES:
        raise McapCorrupt(f"{where}: claims {size} bytes decompressed, more than the limit of "
                          f"{MAX_CHUNK_BYTES}")
    if size > budget:
        raise McapCorrupt(f"{where}: the chunks decompress to more than {MAX_EXPANSION} times "
                          "the file's size (a compression bomb?)")
    if clen > len(body) - pos - 8:
        raise McapCorrupt(f"{where}: compression name runs past the record")
    try:
        compression = body[pos:pos + clen].decode("ascii")
    except UnicodeDecodeError:
        raise McapCorrupt(f"{where}: compression name is not text") from None
    pos += clen
    (dlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if dlen > len(body) - pos:
        raise McapCorrupt(f"{where}: claims {dlen} bytes of records, beyond the record")
    data = _decompress(compression, body[pos:pos + dlen], size, where)
    if len(data) > size:
        raise McapCorrupt(f"{where}: decompresses to more than the {size} bytes it claims")
    if len(data) < size:
        raise McapCorrupt(f"{where}: decompresses to {len(data)} bytes, the chunk claims "
                          f"{size}")
    if crc != 0:
        actual = zlib.crc32(data)
        if actual != crc:
            raise McapCorrupt(f"{where}: CRC mismatch (stored {crc:#010x}, computed "
                              f"{actual:#010x}): the bag is corrupt")
    _check_records(data, where)
    return size


def check_mcap(path: str | Path) -> Layout:
    """Walk ``path``'s records (see the module docstring); raises :class:`McapCorrupt`."""
    path = Path(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise McapCorrupt("not an MCAP file (no MCAP magic at its start)")
        f.seek(max(size - len(MAGIC), 0))
        complete = size >= 2 * len(MAGIC) and f.read(len(MAGIC)) == MAGIC
        out = Layout(size)
        budget = MAX_EXPANSION * size + MAX_CHUNK_BYTES
        pos = len(MAGIC)
        f.seek(pos)
        while pos < size:
            head = f.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                out.truncated_at = pos
                break
            op, length = _RECORD_HEAD.unpack(head)
            end = pos + _RECORD_HEAD.size + length
            if end > size - (len(MAGIC) if complete else 0):
                if complete:
                    raise McapCorrupt(f"the {OP_NAMES.get(op, f'opcode {op:#x}')} record at "
                                      f"byte {pos} claims {length} bytes, beyond the end of "
                                      f"the file ({size} bytes)")
                out.truncated_at = pos
                break
            if op == OP_CHUNK:
                n = _check_chunk(f.read(length), pos, budget)
                budget -= n
                out.decompressed_bytes += n
                out.chunks[pos] = length
            elif op == OP_FOOTER:
                out.footer_at = pos
                f.seek(end)
                pos = end
                break
            else:
                f.seek(end)
            pos = end
        if complete and out.footer_at is None:
            raise McapCorrupt("the file ends with the MCAP magic but has no footer record "
                              "before it")
        return out


class ClampedFile(io.BufferedReader):
    """A binary file whose ``read(n)`` never asks for more than is left of the file: a
    length field of 2^60 read by a seeking MCAP reader is a short read, not a 2^60-byte
    allocation."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(io.FileIO(path, "rb"))
        self._size = os.fstat(self.fileno()).st_size

    def read(self, n: int | None = -1) -> bytes:  # type: ignore[override]
        if n is None or n < 0:
            return super().read()
        return super().read(max(0, min(n, self._size - self.tell())))

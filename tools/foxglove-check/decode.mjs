// Decode every message of an MCAP bag the way Foxglove does, and report what failed.
//
//   node tools/foxglove-check/decode.mjs <bag dir | file.mcap> [--dump out.jsonl]
//
// Foxglove reads a ros2 bag with @mcap/core (records; chunks decompressed by @mcap/support's
// handlers, its own zstd/lz4 WebAssembly builds), parses each `ros2msg` schema with
// @foxglove/rosmsg (`parse(text, {ros2: true})`) and decodes each CDR message with
// @foxglove/rosmsg2-serialization's MessageReader. This script does exactly that for every
// message of every .mcap file of a bag directory (in name order), counts decode errors per
// topic and prints one JSON object on stdout:
//   {"files": [...], "messages": N, "errors": E, "topics": {topic: {type, count, errors}},
//    "first_errors": [{topic, type, error}, ...]}
// With --dump, every decoded message is also written as one JSON line
// {"topic", "type", "log_time_ns", "message"} (64-bit integers as decimal strings, typed arrays
// as arrays), so that a test can compare the decoded values with the run's summary.
// Exit status: 0 if every message decoded, 1 if any failed, 2 for bad input (one line).
import { readdirSync, readFileSync, statSync, openSync, writeSync, closeSync } from "node:fs";
import { join } from "node:path";

import { McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

function fail(msg) {
  process.stderr.write(`foxglove-check: ${msg}\n`);
  process.exit(2);
}

function mcapFiles(path) {
  let st;
  try {
    st = statSync(path);
  } catch {
    fail(`no such bag: ${path}`);
  }
  if (!st.isDirectory()) return [path];
  const files = readdirSync(path).filter((f) => f.endsWith(".mcap")).sort();
  if (files.length === 0) fail(`no .mcap file in ${path}`);
  return files.map((f) => join(path, f));
}

// JSON-safe copy of a decoded message (bigint -> string, typed arrays -> arrays).
function plain(value) {
  if (typeof value === "bigint") return value.toString();
  if (ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (Array.isArray(value)) return value.map(plain);
  if (value !== null && typeof value === "object") {
    const out = {};
    for (const [k, v] of Object.entries(value)) out[k] = plain(v);
    return out;
  }
  return value;
}

const args = process.argv.slice(2);
let dumpPath = null;
const positional = [];
for (let i = 0; i < args.length; i++) {
  if (args[i] === "--dump") {
    dumpPath = args[++i];
    if (!dumpPath) fail("--dump needs a file name");
  } else {
    positional.push(args[i]);
  }
}
if (positional.length !== 1) fail("usage: decode.mjs <bag dir | file.mcap> [--dump out.jsonl]");

const decompressHandlers = await loadDecompressHandlers();
const files = mcapFiles(positional[0]);
const report = { files, messages: 0, errors: 0, topics: {}, first_errors: [] };
const dump = dumpPath ? openSync(dumpPath, "w") : null;

for (const file of files) {
  const schemas = new Map();
  const channels = new Map();
  const readers = new Map(); // schema id -> MessageReader | Error
  const reader = new McapStreamReader({ decompressHandlers });
  reader.append(readFileSync(file));
  for (let rec; (rec = reader.nextRecord()); ) {
    if (rec.type === "Schema") {
      schemas.set(rec.id, rec);
    } else if (rec.type === "Channel") {
      channels.set(rec.id, rec);
    } else if (rec.type === "Message") {
      const ch = channels.get(rec.channelId);
      const schema = ch ? schemas.get(ch.schemaId) : undefined;
      const topic = ch ? ch.topic : `<channel ${rec.channelId}>`;
      const type = schema ? schema.name : "<no schema>";
      const t = (report.topics[topic] ??= { type, count: 0, errors: 0 });
      t.count++;
      report.messages++;
      try {
        if (!schema) throw new Error(`message on channel ${rec.channelId} without a schema`);
        if (schema.encoding !== "ros2msg" || ch.messageEncoding !== "cdr") {
          throw new Error(`not ros2msg/cdr: ${schema.encoding}/${ch.messageEncoding}`);
        }
        let mr = readers.get(schema.id);
        if (mr === undefined) {
          try {
            mr = new MessageReader(parse(new TextDecoder().decode(schema.data), { ros2: true }));
          } catch (e) {
            mr = e instanceof Error ? e : new Error(String(e));
          }
          readers.set(schema.id, mr);
        }
        if (mr instanceof Error) throw mr;
        const msg = mr.readMessage(rec.data);
        if (dump !== null) {
          writeSync(dump, JSON.stringify({
            topic, type, log_time_ns: rec.logTime.toString(), message: plain(msg),
          }) + "\n");
        }
      } catch (e) {
        t.errors++;
        report.errors++;
        if (report.first_errors.length < 20) {
          report.first_errors.push({ topic, type, error: String(e && e.message ? e.message : e) });
        }
      }
    }
  }
  if (!reader.done()) {
    report.errors++;
    report.first_errors.push({ file, error: "incomplete MCAP file (no footer)" });
  }
}
if (dump !== null) closeSync(dump);
process.stdout.write(JSON.stringify(report) + "\n");
process.exit(report.errors === 0 ? 0 : 1);

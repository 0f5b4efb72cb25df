"""Plain-Python tests of the CGM's transmission logic (no ROS): transmissions at the
requested steps, retries without an acknowledgement, rejected requests.
"""

from __future__ import annotations

from aps_cgm.sensor import CgmLogic

# ----- CgmLogic ----------------------------------------------------------------------------

def state_at(t: int) -> float:
    """The glucose sample of step t [mg/dL]."""
    return 100.0 + 0.5 * t


def test_cgm_transmits_at_zero_then_at_requested_steps():
    cgm = CgmLogic()
    requested = {0: 3, 3: 4, 4: 6, 6: 9}  # transmission step -> next step asked for
    sent = []
    for t in range(12):
        tx = cgm.on_sample(t, state_at(t))
        if tx is None:
            continue
        sent.append(t)
        assert tx.step == t and tx.retry == (t > 9)
        assert tx.index == len(sent) - 1 and tx.sequence == len(sent) - 1
        assert tx.samples[-1].step == t and tx.samples[-1].glucose_mg_dl == state_at(t)
        if t in requested:
            assert cgm.on_request(tx.sequence, requested[t]) is None
    assert sent == [0, 3, 4, 6, 9, 10, 11]  # after 9 nobody acknowledges: retries every step
    assert cgm.transmissions == len(sent)
    assert cgm.retries == 2


def test_cgm_retries_when_ack_missing():
    cgm = CgmLogic()
    tx0 = cgm.on_sample(0, state_at(0))
    assert tx0 is not None and not tx0.retry
    tx1 = cgm.on_sample(1, state_at(1))  # no acknowledgment of tx0
    assert tx1 is not None and tx1.retry and tx1.step == 1
    assert tx1.sequence == tx0.sequence + 1 and tx1.index == tx0.index + 1
    assert cgm.retries == 1
    # The late acknowledgment of tx0 is stale; the one of tx1 is accepted.
    assert cgm.on_request(tx0.sequence, 5) is not None
    assert cgm.on_request(tx1.sequence, 5) is None
    assert [cgm.on_sample(t, state_at(t)) for t in (2, 3, 4)] == [None, None, None]
    tx5 = cgm.on_sample(5, state_at(5))
    assert tx5 is not None and not tx5.retry and tx5.index == 2
    assert cgm.transmissions == 3


def test_cgm_rejects_wrong_sequence_and_past_next_step():
    cgm = CgmLogic()
    assert cgm.on_request(0, 3) is not None  # nothing transmitted yet
    cgm.on_sample(0, state_at(0))
    cgm.on_sample(1, state_at(1))            # retry, sequence 1, last step 1
    assert cgm.on_request(7, 4) is not None  # wrong sequence
    assert cgm.on_request(1, 1) is not None  # not after the last transmission
    assert cgm.on_request(1, 0) is not None
    assert cgm.on_request(1, -5) is not None
    # Nothing accepted: still awaiting, so step 2 is another retry.
    tx = cgm.on_sample(2, state_at(2))
    assert tx is not None and tx.retry and tx.sequence == 2
    assert cgm.on_request(2, 3) is None
    assert cgm.on_request(2, 3) is not None  # the same acknowledgment twice
    assert cgm.on_sample(3, state_at(3)) is not None
    assert cgm.transmissions == 4 and cgm.retries == 2

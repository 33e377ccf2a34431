"""The soak's short form (tests/soak.py has the long one): commands over an emulator that
drops, garbles and delays replies, stops answering or faults mid-operation; every episode ends
identical to the fault-free run or in a clean stop, no operation executed twice, no journal row
lost."""
from soak import soak


def test_a_short_soak_under_faults():
    report = soak(episodes=10, seed=7)
    assert report.outcomes["violation"] == 0, report.violations
    assert report.outcomes["identical"] + report.outcomes["clean_stop"] == 10
    # the faults were there: replies lost and garbled, and at least one run cut short
    assert report.faults["dropped"] > 0 and report.faults["corrupted"] > 0
    assert report.outcomes["clean_stop"] > 0 and report.outcomes["identical"] > 0
    assert report.operations > 200

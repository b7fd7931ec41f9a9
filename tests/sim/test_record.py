"""Episode records: the summary's event list."""

from jaxwheel.sim.record import collapse_events


def test_repeats_on_consecutive_steps_collapse_into_one_entry():
    events = [(1.0, "replan"), (2.0, "contact"), (2.1, "contact"), (2.2, "contact"),
              (2.2, "goal 0 reached"), (5.0, "contact"), (5.1, "replan")]
    out = collapse_events(events, dt=0.1)
    assert [(e["t_s"], e["until_s"], e["event"]) for e in out] == [
        (1.0, 1.0, "replan"), (2.0, 2.2, "contact"), (2.2, 2.2, "goal 0 reached"),
        (5.0, 5.0, "contact"), (5.1, 5.1, "replan")]


def test_a_gap_of_more_than_a_step_starts_a_new_entry():
    out = collapse_events([(0.0, "contact"), (0.1, "contact"), (0.5, "contact")], dt=0.1)
    assert [(e["t_s"], e["until_s"]) for e in out] == [(0.0, 0.1), (0.5, 0.5)]
    assert collapse_events([], dt=0.1) == []

"""pifdi_sim.nodes.status_guard.ForeignWriterWatch: the orchestrator's record of writers on
/fault_status other than the graph's isolator (no rclpy). A fresh-clone run once listed the
isolator's topic with a second writer under rmw's unknown node name, for a moment, while
another participant joined the domain; the orchestrator counted it as an intruder and gave
no results. An unnamed endpoint now counts only when its GID is not a named endpoint's and
it stays unnamed for the grace time."""
from pifdi_sim.nodes.status_guard import UNNAMED_GRACE_S, ForeignWriterWatch, StatusGuard

OWN = "/pifdi/fault_isolator"
UNNAMED = "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"


def test_a_named_intruder_counts_at_once_and_once():
    w = ForeignWriterWatch(OWN)
    assert w.update([(OWN, "aa"), ("/pifdi/status_intruder", "bb")], 0.0) == [("/pifdi/status_intruder", "bb")]
    assert w.update([(OWN, "aa"), ("/pifdi/status_intruder", "bb")], 5.0) == []
    assert w.foreign == ["/pifdi/status_intruder"]


def test_an_unnamed_copy_of_a_named_endpoint_is_not_a_writer():
    w = ForeignWriterWatch(OWN)
    w.update([(OWN, "aa")], 0.0)
    for t in (1.0, 10.0, 100.0):
        assert w.update([(OWN, "aa"), (UNNAMED, "aa")], t) == []
    assert w.foreign == []


def test_an_unnamed_endpoint_that_gets_its_name_within_the_grace_time_is_judged_by_it():
    w = ForeignWriterWatch(OWN)
    assert w.update([(UNNAMED, "cc")], 0.0) == []
    assert w.update([(OWN, "cc")], 0.5 * UNNAMED_GRACE_S) == []          # it was the isolator
    assert w.update([(UNNAMED, "cc")], 3.0 * UNNAMED_GRACE_S) == []       # (and a later copy of it)
    assert w.foreign == []


def test_an_endpoint_that_stays_unnamed_counts_after_the_grace_time():
    w = ForeignWriterWatch(OWN)
    assert w.update([(OWN, "aa"), (UNNAMED, "dd")], 0.0) == []
    assert w.update([(OWN, "aa"), (UNNAMED, "dd")], 0.9 * UNNAMED_GRACE_S) == []
    assert w.update([(OWN, "aa"), (UNNAMED, "dd")], 1.1 * UNNAMED_GRACE_S) == [(UNNAMED, "dd")]
    assert w.foreign == [UNNAMED]


def test_the_simulators_guard_ignores_an_unnamed_copy_but_not_an_unnamed_writer():
    g = StatusGuard(OWN, 10**9)
    assert g.check_publishers([(OWN, "aa"), (UNNAMED, "aa")], 1) is None
    why = g.check_publishers([(OWN, "aa"), (UNNAMED, "dd")], 2)
    assert why is not None and "gid dd" in why
    assert g.counts["refused_reconfiguration"] == 1

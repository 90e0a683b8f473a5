"""Which conditions are compared with the paper's Table 1 rows."""

from apomdp.agent.schedule import Every
from apomdp.config import registry
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import condition_params
from apomdp.learning.learners import Learning
from apomdp.report.tables import published_row
from apomdp.scenarios import reduced


def _params(reward="isvr", knobs=None, **kw):
    cond = Condition(
        reduced(),
        registry.reward_family(reward, None, knobs),
        schedule=Every(1),
        trials=2,
        iterations=100,
        **kw,
    )
    return condition_params(cond)


def test_paper_conditions_get_their_row():
    row = published_row(_params())
    assert row is not None
    assert (row.solver, row.reward, row.replan_every) == ("qmdp", "isvr", 1)
    assert row.top3_percent[0] == 71.069
    assert published_row(_params("svr")) is not None


def test_departures_from_the_paper_have_no_row():
    assert published_row(_params(observation_accuracy=0.8)) is None
    assert published_row(_params(knobs={"info_weight_v": 7.5})) is None
    assert published_row(_params(learning=Learning(forgetting=0.9))) is None
    assert published_row(_params("beb")) is None

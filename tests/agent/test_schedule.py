import pytest

from apomdp.agent.schedule import Every, Growing, Never, from_period
from apomdp.errors import ValidationError


def test_schedules():
    assert [i for i in range(1, 101) if Every(20).due(i)] == [20, 40, 60, 80, 100]
    assert all(Every(1).due(i) for i in range(1, 50))
    assert not any(Never().due(i) for i in range(1, 50))
    # the original's "dynamic" t_c = ceil(i/10): every step up to 10, even steps up to 20, ...
    due = [i for i in range(1, 31) if Growing().due(i)]
    assert due == [*range(1, 11), 12, 14, 16, 18, 20, 21, 24, 27, 30]
    assert isinstance(from_period(0), Never)
    assert from_period(7) == Every(7)
    with pytest.raises(ValidationError, match="replan_every"):
        from_period(-1)
    with pytest.raises(ValidationError):
        Every(0)

"""Rewards: what the robot is paid for an action, from the learned model and ``V(s)``.

The paper's state-value rewards SVR, ISVR and MSVR (Eq. 8-11) and a fixed reward
(:mod:`~apomdp.rewards.state_value`), the bonuses exploration strategies add to them
(:mod:`~apomdp.rewards.bonuses`), and the protocols every reward scheme, action rule and
planning-model shaping follows (:mod:`~apomdp.rewards.schemes`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.rewards.bonuses import (
        BEBBonus,
        Bonus,
        EntropyBonus,
        InformationGainBonus,
        MBIEBonus,
        ShapedReward,
    )
    from apomdp.rewards.schemes import ActionRule, ModelShaping, RewardFamily, RewardScheme
    from apomdp.rewards.state_value import (
        ISVR,
        MSVR,
        SVR,
        FixedReward,
        StateValueFamily,
        StateValueReward,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "ActionRule": "apomdp.rewards.schemes",
    "BEBBonus": "apomdp.rewards.bonuses",
    "Bonus": "apomdp.rewards.bonuses",
    "EntropyBonus": "apomdp.rewards.bonuses",
    "FixedReward": "apomdp.rewards.state_value",
    "ISVR": "apomdp.rewards.state_value",
    "InformationGainBonus": "apomdp.rewards.bonuses",
    "MBIEBonus": "apomdp.rewards.bonuses",
    "MSVR": "apomdp.rewards.state_value",
    "ModelShaping": "apomdp.rewards.schemes",
    "RewardFamily": "apomdp.rewards.schemes",
    "RewardScheme": "apomdp.rewards.schemes",
    "SVR": "apomdp.rewards.state_value",
    "ShapedReward": "apomdp.rewards.bonuses",
    "StateValueFamily": "apomdp.rewards.state_value",
    "StateValueReward": "apomdp.rewards.state_value",
}

__all__ = [
    "ISVR",
    "MSVR",
    "SVR",
    "ActionRule",
    "BEBBonus",
    "Bonus",
    "EntropyBonus",
    "FixedReward",
    "InformationGainBonus",
    "MBIEBonus",
    "ModelShaping",
    "RewardFamily",
    "RewardScheme",
    "ShapedReward",
    "StateValueFamily",
    "StateValueReward",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value

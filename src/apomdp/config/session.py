"""A session's configuration: the session knobs of the option table, checked.

The fields are those of :mod:`apomdp.config.fields` offered on the session surface (scenario,
reward and its ``params``, solver and its knobs, ``replan_every``, ``values``, ``replan``,
``seed``, ``spawn_key``, ``population`` and ``population_prior``, the model and learner knobs);
each is checked by the table's kind and refused where it does not apply, with the same message
as on the command line. The stored
form (:meth:`SessionConfig.to_json`) keeps exactly what was given (plus what the service
pinned: a drawn seed, tuned defaults), so a restart rebuilds the same session even after
defaults change.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from apomdp.config import build, registry
from apomdp.config.fields import Surface, knobs
from apomdp.config.kinds import shown
from apomdp.config.options import Options, check_options
from apomdp.errors import ValidationError
from apomdp.rewards.schemes import RewardFamily

#: What a session's id and a population's name may be (a generated session id is 32 hex
#: digits).
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")

#: Session fields, in table order.
CONFIG_KEYS = tuple(k.name for k in knobs(Surface.SESSION))


def check_name(name: Any, field_name: str) -> str:
    """A session's id or a population's name, checked.

    Raises
    ------
    ValidationError
        Naming ``field_name``, unless it is 1 to 64 letters, digits, ``_``, ``.`` or ``-``,
        starting with a letter or digit.
    """
    if not isinstance(name, str) or NAME.fullmatch(name) is None:
        raise ValidationError(
            field_name,
            "must be 1 to 64 letters, digits, '_', '.' or '-' (starting with a letter or "
            f"digit), got {shown(name)}",
        )
    return name


def as_param_error(e: ValidationError) -> ValidationError:
    """A reward-knob error named as the request field ``params.<knob>``."""
    if isinstance(e, registry.ParamError):
        return ValidationError(f"params.{e.field}", e.message)
    return e


@dataclass(frozen=True)
class SessionConfig:
    """The checked configuration of one session.

    Build it with :meth:`from_mapping` (a JSON object: the request body or the stored form).

    Attributes
    ----------
    options
        Every session knob's value (defaults filled in) and which were given.
    """

    options: Options

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> SessionConfig:
        """Check a JSON object; an unknown key, a bad value or a knob that does not apply is
        refused naming the field (and nothing is created)."""
        if not isinstance(data, Mapping):
            raise ValidationError("body", "must be a JSON object")
        if "scenario" not in data or data["scenario"] is None:
            for key in data:  # an unknown key first: usually the misspelt scenario
                if key not in CONFIG_KEYS:
                    break
            else:
                raise ValidationError("scenario", "required field missing")
        options = check_options(data, Surface.SESSION)
        reward = options["reward"]
        if reward not in registry.SESSION_REWARDS:
            raise ValidationError(
                "reward",
                f"{reward} plans on the simulated user's true dynamics, which a session does not "
                f"have (choose from {', '.join(registry.SESSION_REWARDS)})",
            )
        if options["population"] is not None:
            check_name(options["population"], "population")
        elif options["population_prior"] is not None:
            raise ValidationError(
                "population_prior", "only applies to sessions in a population (give population)"
            )
        config = cls(options)
        config.family()  # knobs that contradict each other
        return config

    # ---------------------------------------------------------------- access
    def __getitem__(self, name: str) -> Any:
        return self.options[name]

    @property
    def reward(self) -> str:
        """The reward's registry name."""
        return str(self.options["reward"])

    @property
    def background(self) -> bool:
        """Whether re-plans run in the background (``replan = "background"``)."""
        return bool(self.options["replan"] == "background")

    @property
    def seed(self) -> int | None:
        """The root seed (``None``: not given, drawn when needed)."""
        seed = self.options["seed"]
        return None if seed is None else int(seed)

    @property
    def population(self) -> str | None:
        """The population the session joins (``None``: none)."""
        name = self.options["population"]
        return None if name is None else str(name)

    @property
    def population_prior(self) -> str:
        """The population prior's kind: as given, ``mixture`` in a population, else ``none``."""
        kind = self.options["population_prior"]
        if kind is not None:
            return str(kind)
        return "none" if self.population is None else "mixture"

    @property
    def params(self) -> dict[str, float]:
        """The reward's knobs as given (and pinned)."""
        return dict(self.options["params"] or {})

    def replace(self, **changes: Any) -> SessionConfig:
        """The same configuration with ``changes`` given (e.g. a drawn seed)."""
        values = {**self.options.values, **changes}
        return SessionConfig(Options(values, self.options.given | set(changes)))

    def family(self) -> RewardFamily:
        """The reward family with its knobs (converted with the session's discount).

        Raises
        ------
        ValidationError
            Naming the knob as ``params.<name>`` (or ``info_weight``).
        """
        try:
            return build.reward_of(self.options)
        except ValidationError as e:
            raise as_param_error(e) from None

    def to_json(self) -> dict[str, Any]:
        """The stored form: every session field, ``null`` where it was not given."""
        out: dict[str, Any] = {}
        for key in CONFIG_KEYS:
            value = self.options[key] if key in self.options.given else None
            out[key] = list(value) if isinstance(value, tuple) else value
        return out

    def __repr__(self) -> str:
        return f"SessionConfig({shown(self.options.given_values(), 200)})"

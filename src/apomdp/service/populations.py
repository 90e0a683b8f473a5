"""Populations of sessions: a new session's prior, fit from the sessions before it.

A session may join a named population (``"population": "ward-3"``). When it is created, its
prior is fit (:func:`~apomdp.priors.population.fit_population_prior`, ``population_prior``
``pooled`` or ``mixture``, the default) from the transition counts of the population's stored
sessions at that moment — running or not: the service has no "finished" state — as the
simulator fits each wave's prior from the earlier waves' users
(:mod:`apomdp.experiments.waves`). Its members are those sessions with at least one transition
(two steps), each with its first ``n`` steps, ``n`` its step count then; the population's
first session (or one whose members have no transition yet) starts from the flat prior, like
the first simulated wave. ``population_prior: "none"`` joins the population without using it.

What is recorded, with the session and in the same transaction
(:class:`~apomdp.service.store.Membership`): the population, the kind, the model's shape, the
fit's seed, the members ``(id, n)`` and the fitted prior itself (:func:`prior_to_json`: its
sparse cells, per-type pseudo-counts and weights, exact). A restart rebuilds the learner from
that record, not by fitting again, so the rebuilt prior is bit for bit the one the session
started from whatever happened since: members that went on stepping, members deleted (which
is therefore allowed), or a later version whose fit differs. The members' first ``n`` steps
and the seed reproduce the fit offline (:func:`member_counts`, :func:`prior_generator`).

The fit's stream is ``SeedSequence(seed, spawn_key=(0x706F70, 0x707269, *spawn_key))``
(:data:`~apomdp.priors.population.PRIOR_SPAWN_KEY` followed by the session's spawn key):
with ``spawn_key = [w]`` it is the stream of wave ``w``'s fit in ``apomdp simulate --seed
seed``. ``seed`` is the session's seed, or one drawn at random and recorded.

Every session of a population has the same numbers of states and actions (counts of
different models cannot be pooled); a session of another shape is refused.
"""

from __future__ import annotations

import hashlib
import secrets
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.memory import human
from apomdp.config.kinds import shown
from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR
from apomdp.learning.learners import Learning
from apomdp.priors.factored import FactorLayout
from apomdp.priors.population import (
    FIT_COPIES,
    PRIOR_SPAWN_KEY,
    PopulationPrior,
    fit_population_prior,
    user_counts,
)
from apomdp.problem.spaces import StateSpace
from apomdp.service.errors import NotFound
from apomdp.service.store import Membership, MemberSteps, Store
from apomdp.service.views import PopulationSummary

FloatArray = NDArray[np.float64]

#: What a population's name may be (as a caller-chosen session id).

#: The kind a session in a population uses when ``population_prior`` is not given.
DEFAULT_KIND = "mixture"

#: Version of :func:`prior_to_json`'s format.
PRIOR_FORMAT = 1

#: Root seed of ``GET /v1/populations/{name}``'s preview fits.
PREVIEW_SEED = 0


def prior_generator(seed: int, spawn_key: Sequence[int] = ()) -> np.random.Generator:
    """The stream of a session's prior fit: ``SeedSequence(seed, spawn_key=PRIOR_SPAWN_KEY +
    spawn_key)`` (see the module docstring)."""
    seq = np.random.SeedSequence(int(seed), spawn_key=(*PRIOR_SPAWN_KEY, *spawn_key))
    return np.random.Generator(np.random.PCG64(seq))


def member_counts(
    members: Sequence[MemberSteps],
    n_states: int,
    n_actions: int,
    layout: FactorLayout | None = None,
) -> tuple[FloatArray, tuple[tuple[str, int], ...]]:
    """The transition counts of the members that have any, and who they are.

    Parameters
    ----------
    members
        Sessions with their steps (as :meth:`Store.population_steps` returns them).
    n_states, n_actions
        The population's ``S`` and ``A``.
    layout
        For a factored learner, its factor layout (then the counts are factor counts).

    Returns
    -------
    tuple
        ``N[u, a, s, s']`` of every session with at least two steps (``(U, A, S, S)``, ``U``
        possibly 0; with ``layout``, ``(U, n_cells)``), and their ``(id, steps)`` in the same
        order.
    """
    used = [m for m in members if len(m.states) >= 2]
    shape = (n_actions, n_states, n_states) if layout is None else (layout.n_cells,)
    out = np.zeros((len(used), *shape))
    for u, m in enumerate(used):
        states = np.asarray(m.states, dtype=np.int64)[None, :]
        actions = np.asarray(m.actions[:-1], dtype=np.int64)[None, :]
        out[u] = (
            user_counts(states, actions, n_states, n_actions)[0]
            if layout is None
            else layout.user_counts(states, actions)[0]
        )
    return out, tuple((m.id, len(m.states)) for m in used)


#: Most memory a prior's fit may take at a session's creation (the members' counts and the
#: fit's working copies, :data:`~apomdp.priors.population.FIT_COPIES` of them).
MAX_FIT_BYTES = 1 << 30


def check_fit_size(
    members: int, n_states: int, n_actions: int, layout: FactorLayout | None
) -> None:
    """Refuse a fit whose members' counts would not fit :data:`MAX_FIT_BYTES`.

    Raises
    ------
    ValidationError
        Naming ``population_prior``, with the estimate and what would fit.
    """
    cells = n_actions * n_states * n_states if layout is None else layout.n_cells
    need = members * cells * 8 * FIT_COPIES
    if need > MAX_FIT_BYTES:
        hint = "; a factored learner (factored) fits on far fewer cells" if layout is None else ""
        raise ValidationError(
            "population_prior",
            f"fitting from {members} sessions of {n_states} states x {n_actions} actions needs "
            f"about {human(need)}, over the {human(MAX_FIT_BYTES)} a creation may use{hint}",
        )


def layout_of(learning: Learning, space: StateSpace, n_actions: int) -> FactorLayout | None:
    """The factor layout a factored learner's prior lives on (``None``: a flat learner)."""
    if not learning.factored:
        return None
    return FactorLayout(space, n_actions, learning.parents, learning.effects)


def fit(
    kind: str,
    counts: FloatArray,
    seed: int,
    spawn_key: Sequence[int] = (),
    prior: float = 1e-3,
    layout: FactorLayout | None = None,
) -> PopulationPrior | None:
    """The ``kind`` prior of ``counts`` (``None``: kind ``none``, or no member)."""
    if kind == "none" or counts.shape[0] == 0:
        return None
    return fit_population_prior(
        kind, counts, prior_generator(seed, spawn_key), prior=prior, layout=layout
    )


# ------------------------------------------------------------------ records
def prior_to_json(p: PopulationPrior) -> dict[str, Any]:
    """A fitted prior as plain, exact data (floats round-trip through JSON).

    A mixture's per-type Dirichlet ``alpha_k`` is stored on the prior's cells only, with the
    one value every other cell has (the floor) — or whole, should the cells off the support
    ever differ (a factored learner's few factor cells are always stored whole). A factored
    prior's layout is not stored: it is the session's learner's (:func:`layout_of`).
    """
    out: dict[str, Any] = {
        "format": PRIOR_FORMAT,
        "kind": p.kind,
        "n_states": p.n_states,
        "n_actions": p.n_actions,
        "floor": p.floor,
        "keys": p.keys.tolist(),
        "type_base": p.type_base.tolist(),
        "weights": p.weights.tolist(),
        "users": int(p.users),
    }
    if p.layout is not None:
        out["factored"] = True
    if p.alpha is not None and p.layout is not None:
        out["alpha_dense"] = p.alpha.tolist()
    elif p.alpha is not None:
        off = np.ones(p.alpha.shape[1], dtype=bool)
        off[p.keys] = False
        rest = p.alpha[:, off]
        if rest.size == 0 or np.all(rest == rest.flat[0]):
            out["alpha"] = p.alpha[:, p.keys].tolist()
            out["alpha_rest"] = float(rest.flat[0]) if rest.size else p.floor
        else:  # pragma: no cover - the fit keeps every other cell at the floor
            out["alpha_dense"] = p.alpha.tolist()
    return out


def prior_from_json(data: dict[str, Any], layout: FactorLayout | None = None) -> PopulationPrior:
    """The prior :func:`prior_to_json` stored (``layout``: the session's factor layout, for a
    factored learner's prior).

    Raises
    ------
    ValidationError
        If the record is not such a prior, or is a factored one without a factored learner
        (naming ``population.prior``).
    """
    where = "population.prior"
    if not isinstance(data, dict) or data.get("format") != PRIOR_FORMAT:
        raise ValidationError(where, f"is not a stored prior of format {PRIOR_FORMAT}")
    if bool(data.get("factored", False)) != (layout is not None):
        raise ValidationError(where, "was fit for another learner (flat or factored)")
    try:
        n_s, n_a = int(data["n_states"]), int(data["n_actions"])
        keys = np.asarray(data["keys"], dtype=np.int64).reshape(-1)
        type_base = np.asarray(data["type_base"], dtype=np.float64)
        weights = np.asarray(data["weights"], dtype=np.float64).reshape(-1)
        alpha = None
        if data["kind"] == "mixture":
            if "alpha_dense" in data:
                alpha = np.asarray(data["alpha_dense"], dtype=np.float64)
            else:
                on_keys = np.asarray(data["alpha"], dtype=np.float64)
                alpha = np.full((type_base.shape[0], n_s * n_a * n_s), float(data["alpha_rest"]))
                alpha[:, keys] = on_keys
        prior = PopulationPrior(
            str(data["kind"]), n_s, n_a, float(data["floor"]), keys, type_base, alpha, weights,
            int(data["users"]), layout,
        )  # fmt: skip
        prior.learner()  # checks the arrays' shapes and ranges
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise ValidationError(where, f"is corrupt ({e})") from None
    return prior


def prior_digest(p: PopulationPrior | None) -> str | None:
    """A short hash of a prior's arrays (``None`` for the flat prior): equal digests, equal
    priors."""
    if p is None:
        return None
    h = hashlib.sha256(f"{p.kind}:{p.n_states}:{p.n_actions}:{p.floor!r}:{p.users}".encode())
    for arr in (p.keys, p.type_base, p.weights, p.alpha):
        if arr is not None:
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]


def prior_bytes(p: PopulationPrior) -> int:
    """Estimated memory a session's learner holds for prior ``p`` (a mixture's per-type
    Dirichlet over every cell dominates: ``K * S * A * S`` floats)."""
    n = int(p.keys.size)
    alpha = 0 if p.alpha is None else int(p.alpha.nbytes)
    return alpha + 2 * int(p.type_base.nbytes) + 3 * 8 * n


# ------------------------------------------------------------------- joining
def check_learner(kind: str, learning: Learning) -> None:
    """Refuse a fitted prior on a learner that forgets or keeps a window."""
    if kind != "none" and (learning.forgetting != 1.0 or learning.window is not None):
        raise ValidationError(
            "population_prior",
            f"{kind} needs a learner without forgetting or a window; use none to join the "
            "population without its prior",
        )


def join(
    store: Store,
    name: str,
    kind: str,
    n_states: int,
    n_actions: int,
    seed: int | None,
    spawn_key: Sequence[int],
    prior: float,
    layout: FactorLayout | None = None,
) -> tuple[Membership, PopulationPrior | None]:
    """A new session's membership of population ``name`` and the prior it starts from.

    Parameters
    ----------
    store
        Where the population's sessions are.
    name, kind
        The population and the prior's kind (``none``, ``pooled``, ``mixture``).
    n_states, n_actions
        The new session's model shape (the population's, if it has sessions).
    seed
        The session's seed (``None``: one is drawn, and recorded in the membership).
    spawn_key
        The session's spawn key.
    prior
        The session's pseudo-count ``c`` (the prior's floor is a hundredth of it).
    layout
        A factored learner's factor layout (:func:`layout_of`; ``None``: flat).

    Raises
    ------
    ValidationError
        Naming ``population`` if its sessions have another shape.
    """
    shape = store.population_shape(name)
    if shape is not None and shape != (n_states, n_actions):
        raise ValidationError(
            "population",
            f"{name!r} holds sessions of {shape[0]} states and {shape[1]} actions; this "
            f"session's scenario has {n_states} and {n_actions}",
        )
    if kind == "none":
        return Membership(name, kind, n_states, n_actions), None
    steps = store.population_steps(name)
    check_fit_size(sum(len(m.states) >= 2 for m in steps), n_states, n_actions, layout)
    counts, members = member_counts(steps, n_states, n_actions, layout)
    if not members:  # the first session of its population: the flat prior
        return Membership(name, kind, n_states, n_actions), None
    fit_seed = int(seed) if seed is not None else secrets.randbits(63)
    fitted = fit(kind, counts, fit_seed, spawn_key, prior, layout)
    assert fitted is not None
    record = Membership(name, kind, n_states, n_actions, fit_seed, prior_to_json(fitted), members)
    return record, fitted


def restored_prior(
    m: Membership | None, layout: FactorLayout | None = None
) -> PopulationPrior | None:
    """The prior a stored membership recorded (``None``: the flat prior; ``layout``: the
    session's factor layout, for a factored learner)."""
    if m is None or m.prior is None:
        return None
    p = prior_from_json(m.prior, layout)
    if (p.n_states, p.n_actions) != (m.n_states, m.n_actions):
        raise ValidationError("population.prior", "does not fit the session's model")
    return p


# ------------------------------------------------------------------ summaries
class PopulationPreviews:
    """``GET /v1/populations/{name}``: the population's sessions and what a new one would get.

    The preview fit (seed :data:`PREVIEW_SEED`, no spawn key, the default pseudo-count) is
    cached per population and kind, keyed by the sessions' step counts: a request after no
    new step costs one indexed query per session; after a step it fits again (the cost of a
    new session's creation, which grows with the members' transitions and the model's size).
    Fits of one population run one at a time.

    Parameters
    ----------
    store
        Where the sessions are.
    max_entries
        Cached previews kept (the least recently used are dropped).
    """

    def __init__(self, store: Store, max_entries: int = 256) -> None:
        self.store = store
        self.max_entries = int(max_entries)
        self._cache: OrderedDict[tuple[str, str], tuple[Any, dict[str, Any] | None]] = OrderedDict()
        self._lock = threading.Lock()
        self._fitting: dict[str, threading.Lock] = {}

    def _cached(self, key: tuple[str, str], sessions: Any) -> tuple[bool, dict[str, Any] | None]:
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None and hit[0] == sessions:
                self._cache.move_to_end(key)
                return True, hit[1]
        return False, None

    def summary(self, name: str, kind: str = DEFAULT_KIND) -> PopulationSummary:
        """The population's sessions (ids and steps, oldest first), its transitions, and the
        prior a new session of kind ``kind`` would start from now.

        Raises
        ------
        NotFound
            If no stored session is in population ``name``.
        """
        sessions = tuple(self.store.population(name))
        shape = self.store.population_shape(name)
        if not sessions or shape is None:
            raise NotFound("population", f"no population {shown(name)}")
        key = (name, kind)
        hit, desc = self._cached(key, sessions)
        if not hit and kind != "none":
            with self._lock:
                gate = self._fitting.setdefault(name, threading.Lock())
            with gate:
                hit, desc = self._cached(key, sessions)
                if not hit:
                    members = self.store.population_steps(name)
                    sessions = tuple((m.id, len(m.states)) for m in members)
                    counts, _ = member_counts(members, *shape)
                    p = fit(kind, counts, PREVIEW_SEED, (), DEFAULT_PRIOR)
                    desc = None if p is None else p.describe()
                    with self._lock:
                        self._cache[key] = (sessions, desc)
                        self._cache.move_to_end(key)
                        while len(self._cache) > self.max_entries:
                            self._cache.popitem(last=False)
        return PopulationSummary(
            name=name,
            n_states=shape[0],
            n_actions=shape[1],
            sessions=sessions,
            samples=sum(max(n - 1, 0) for _, n in sessions),
            kind=kind,
            next_prior=desc,
        )

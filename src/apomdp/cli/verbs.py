"""The verbs of the ``apomdp`` command line: the module that registers each, and its summary.

This table is apart from the verb modules so that ``apomdp --help`` (and a mistyped verb) can
list every verb without importing any of them: their options pull in numpy, the agent and the
registries. Each module's ``register`` takes its verbs' one-line summaries from here, so a
summary is written once.
"""

from __future__ import annotations

from typing import NamedTuple


class Verb(NamedTuple):
    """A verb: the module of ``apomdp.cli`` with its ``register``, and its one-line summary."""

    module: str
    summary: str


#: Every verb, in the order of ``--help``. A command that starts with its verb imports that
#: module alone (``solve`` loads no simulator, ``simulate`` no server).
VERBS: dict[str, Verb] = {
    "simulate": Verb("simulate_cmds", "run one condition against simulated users"),
    "table1": Verb("simulate_cmds", "reproduce the QMDP rows of the paper's Table 1"),
    "scenario": Verb("scenario_cmds", "describe and validate a scenario"),
    "solve": Verb("model_cmds", "solve a .pomdp file (SARSOP, QMDP or PBVI)"),
    "convert": Verb("model_cmds", "read, validate and rewrite a .pomdp file canonically"),
    "info": Verb("model_cmds", "sizes, discount and checks of a .pomdp file"),
    "plan": Verb("online_cmds", "plan online on a .pomdp file (POMCP): a decision, returns"),
    "run": Verb("experiment_cmds", "run an experiment spec (TOML grid) into a results directory"),
    "reproduce": Verb("experiment_cmds", "reproduce the paper's simulations: Table 1 and Fig. 7"),
    "plot": Verb("experiment_cmds", "rebuild tables, figures and index.html from stored results"),
    "serve": Verb("server_cmds", "run the policy service for robots (HTTP/JSON)"),
    "conduct": Verb("server_cmds", "play simulated users against a running server"),
    "interact": Verb("server_cmds", "be the user at the terminal"),
    "export": Verb(
        "export_cmds", "write a session or a simulated trial as an MCAP recording (Foxglove, ROS 2)"
    ),
    "ros1": Verb("ros1_cmds", "serve a session as a ROS 1 node (apomdp/get_action)"),
    "study": Verb("study_cmds", "run a user study: participants, conditions, answers, report"),
    "store": Verb("store_cmds", "migrate a session store, or copy it (SQLite <-> PostgreSQL)"),
}


def summary(verb: str) -> str:
    """The one-line summary of ``verb`` (its ``help`` in the parser)."""
    return VERBS[verb].summary

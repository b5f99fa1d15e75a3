"""The ablation's variants: rows of the learner table that differ from CQL in exactly the parts
their names list, trained by the one loop."""

import dataclasses

import pytest
from helpers import SMALL

from iqlsim.planner.algorithms import (
    ABLATION,
    PARTS,
    VARIANTS,
    algo_label,
    get_algorithm,
    parts_of,
)
from iqlsim.planner.config import ALGORITHMS
from iqlsim.planner.plan import plan
from iqlsim.planner.protocols import protocol_config

FIELDS = ("init", "selection", "reward", "update")
CQL = get_algorithm("cql")
IQL = get_algorithm("iql")
NNQL = get_algorithm("nnql")


def _differs_from_cql(name: str) -> set[str]:
    algorithm = get_algorithm(name)
    return {field for field in FIELDS if getattr(algorithm, field) != getattr(CQL, field)}


@pytest.mark.parametrize("name", ABLATION)
def test_each_variant_differs_from_cql_in_exactly_its_named_parts(name):
    named = set(name.split("+")[1:]) if "+" in name else set()
    if name == "iql":
        named = {"eq3", "alg3", "alg4"}
    field_of = {suffix: field for suffix, field, _, _ in PARTS}
    expected = {field_of[part] for part in named}
    if name.startswith("nnql+"):
        expected.add("init")  # the wave prior in place of Eq. 3
    assert _differs_from_cql(name) == expected
    # and where it differs it takes IQL's part (or, for the prior of nnql+..., NNQL's)
    for suffix, field, value, _ in PARTS:
        if suffix in named:
            assert getattr(get_algorithm(name), field) == value == getattr(IQL, field)
    if name.startswith("nnql+"):
        assert get_algorithm(name).init == NNQL.init == "wave"


def test_the_design_is_the_eight_combinations_then_the_wave_prior():
    combos = {tuple(part in parts_of(name) for part, *_ in PARTS) for name in ABLATION[:8]}
    assert len(combos) == 8 and ABLATION[0] == "cql" and ABLATION[7] == "iql"
    assert parts_of(ABLATION[8]) == ("wave", "alg3", "alg4")
    assert not set(VARIANTS) & set(ALGORITHMS)


def test_parts_are_read_from_the_table_not_the_name():
    assert parts_of("iql") == ("eq3", "alg3", "alg4") and parts_of("cql") == ()
    assert parts_of("nnql") == ("wave",) and parts_of("sarsa") == ("sarsa",)


def test_labels_come_from_the_table():
    assert algo_label("cql+eq3+alg4") == "CQL + Eq. 3 + Alg. 4"
    assert algo_label("iql") == "IQL" and algo_label("shortest") == "shortest"


@pytest.mark.parametrize("name", VARIANTS)
def test_every_variant_trains_and_is_judged_against_its_own_reward(name):
    config = dataclasses.replace(protocol_config("anneal"), max_episodes=30)
    result = plan(SMALL, name, 1, config)
    assert result.algo == name and result.oracle is not None
    # the optimum it is judged by is that of its own reward: Alg. 4's when it has the part
    classic = plan(SMALL, "cql", 1, config).regret["optimum_return"]
    iql = plan(SMALL, "iql", 1, config).regret["optimum_return"]
    expected = iql if "alg4" in parts_of(name) else classic
    assert result.regret["optimum_return"] == expected

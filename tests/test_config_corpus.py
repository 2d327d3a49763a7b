"""Every file of the broken-config corpus (tests/data/broken) fails with a message that names the
file, the key and the rule given in the file's own '# expect: key :: reason' header."""
from pathlib import Path

import pytest

from hydroexo_control.bringup import _validate
from hydroexo_control.controllers import ControllerGains
from hydroexo_control.runs.scenario import load_scenario
from hydroexo_sim.config import ConfigError
from hydroexo_sim.model import ExoParams

CORPUS = sorted((Path(__file__).parent / "data" / "broken").glob("*.yaml"))
LOADERS = {"exo": ExoParams.from_yaml, "gains": ControllerGains.from_yaml, "scenario": load_scenario,
           "node": _validate}


def expectation(path: Path):
    for line in path.read_text().splitlines():
        if line.startswith("# expect:"):
            key, reason = line[len("# expect:"):].split("::")
            return key.strip(), reason.strip()
    raise AssertionError(f"{path} has no '# expect:' line")


def test_the_corpus_covers_every_kind_of_file():
    assert {p.name.split("_")[0] for p in CORPUS} == set(LOADERS)
    assert len(CORPUS) >= 20


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_broken_file_is_named_with_key_and_rule(path):
    key, reason = expectation(path)
    with pytest.raises(ConfigError) as err:
        LOADERS[path.name.split("_")[0]](path)
    msg = str(err.value)
    assert str(path) in msg, msg
    assert f": {key}:" in msg or f".{key}:" in msg, msg
    assert reason in msg, msg

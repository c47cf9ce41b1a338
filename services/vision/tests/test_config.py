"""The vision processes' settings come from the graph's one loader (Rust remora_config, through
the extension module): the same defaults, the same validation and the same error messages as
every other process; nothing is parsed in Python."""

import os
import subprocess
import sys

import pytest

from remora_vision import config
from vision_paths import ROOT

SCENARIO = os.path.join(ROOT, "scenarios", "paper-circle-025-vision.toml")


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_defaults_are_the_rust_configs():
    s = config.load(None, None)
    rust = subprocess.run([os.path.join(ROOT, "target", "release", "remora-recorder"), "--check-config"],
                          capture_output=True, text=True, check=False)
    assert rust.returncode == 0, rust.stderr
    assert s.namespace in rust.stdout  # the same default namespace
    assert (s.vision["source"], s.source(), s.render["supersample"]) == ("auto", "v4l2", 2)
    assert len(s.render["distortion"]) == 5


def test_file_scenario_and_namespace_are_merged_by_the_loader(tmp_path):
    c = write(tmp_path, "c.toml", '[vehicle]\nnamespace = "abc"\n[vision]\nlayout = "nested"\n')
    s = config.load(c, SCENARIO, "ns-2")
    assert s.namespace == "ns-2" and s.vision["layout"] == "nested"
    assert s.has_scenario and s.source() == "shm" and s.camera_model == "render"


@pytest.mark.parametrize("text, key", [
    ("[vision.render]\nsupersample = 5\n", "vision.render.supersample"),  # [1, 4], as in vision.rs
    ("[vision.render]\ndistortion = [0.1, 0.0]\n", "distortion"),
    ("[vision]\nbogus = 1\n", "bogus"),
    ("[vision]\nsource = \"usb\"\n", "vision.source"),
    ('[vehicle]\nnamespace = "Bad NS"\n', "vehicle.namespace"),
])
def test_a_bad_value_is_refused_with_its_key(tmp_path, text, key):
    with pytest.raises(config.SettingsError, match=key.replace(".", r"\.")):
        config.load(write(tmp_path, "bad.toml", text), None)


def test_the_process_exits_2_naming_the_key(tmp_path):
    bad = write(tmp_path, "bad.toml", "[vision.render]\nsupersample = 0\n")
    r = subprocess.run([sys.executable, "-m", "remora_vision", "--config", bad, "--check-config"],
                       capture_output=True, text=True, cwd=ROOT, check=False)
    assert r.returncode == 2 and "vision.render.supersample" in r.stderr and r.stdout == "", r.stderr

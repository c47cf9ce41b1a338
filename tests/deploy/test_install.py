"""deploy/install.sh into a temporary DESTDIR: the tree it produces, that the installed units
reference only paths that exist in it, upgrade (config kept), rollback and uninstall."""

import os
import shutil
import subprocess

from deploylib import DEPLOY, UNITS, VERSION, parse_unit, run_install, words

# Paths a unit may name that a DESTDIR cannot hold: kernel file systems, and the directory
# systemd-tmpfiles creates at boot (checked in tmpfiles.d below).
RUNTIME_PATHS = {"/dev/shm", "/tmp/iceoryx2"}


def test_the_install_produces_the_expected_tree(installed, bundle, graph):
    d = installed
    current = d / "opt/remora/current"
    assert os.readlink(current) == f"releases/{VERSION}"
    assert (current / "VERSION").read_text().strip() == VERSION
    for p in graph["vehicle"]:
        if p["runtime"] == "rust":
            assert os.access(current / "bin" / p["binary"], os.X_OK), p["binary"]
    assert os.access(current / "bin/remora", os.X_OK)
    # only the vehicle's binaries: remora and the graph's Rust vehicle processes (the optional
    # ones, e.g. the viewer, included), no test helper
    shipped = {f.name for f in (current / "bin").iterdir()}
    vehicle = graph["vehicle"] + graph["vehicle_optional"]
    assert shipped == {"remora"} | {p["binary"] for p in vehicle if p["runtime"] == "rust"}, shipped
    assert os.readlink(d / "usr/local/bin/remora") == "/opt/remora/current/bin/remora"
    site = list((current / "venv/lib").glob("python3.*/site-packages"))
    assert len(site) == 1, site
    for pkg in ("remora_vision", "numpy", "cv2"):
        assert (site[0] / pkg).is_dir(), pkg
    # the extension module is the board's: an aarch64 ELF
    (ext,) = (site[0] / "remora_vision").glob("_bus*.so")
    assert ext.read_bytes()[18:20] == (183).to_bytes(2, "little"), "not aarch64 (EM_AARCH64)"
    assert (d / "etc/remora/remora.toml").read_bytes() == (DEPLOY / "remora.toml").read_bytes()
    for f in list(UNITS.glob("remora-*.service")) + [UNITS / "remora.target"]:
        assert (d / "etc/systemd/system" / f.name).read_bytes() == f.read_bytes(), f.name
    for conf in UNITS.glob("realtime/*/50-realtime.conf"):
        staged = d / "etc/systemd/system" / conf.parent.name / conf.name
        assert staged.read_bytes() == conf.read_bytes(), conf.parent.name
    assert (d / "etc/sysusers.d/remora.conf").exists()
    assert (d / "etc/tmpfiles.d/remora.conf").exists()
    assert (d / "var/lib/remora/flights").is_dir()


def test_installed_units_reference_only_existing_paths(installed):
    d = installed
    tmpfiles = (d / "etc/tmpfiles.d/remora.conf").read_text()
    for f in sorted((d / "etc/systemd/system").glob("remora-*.service")):
        unit = parse_unit(f)
        s = unit["Service"]
        paths = [w for w in words(unit, "Service", "ExecStart") if w.startswith("/")]
        paths += words(unit, "Service", "ReadWritePaths") + words(unit, "Service", "ReadOnlyPaths")
        assert paths, f.name
        for p in paths:
            p = p.lstrip("-+")
            if p in RUNTIME_PATHS:
                if p.startswith("/tmp/"):
                    assert f"d {p} " in tmpfiles, f"{f.name}: {p} is created by no tmpfiles.d entry"
                continue
            target = d / p.lstrip("/")
            if target.is_symlink() and os.readlink(target).startswith("/"):
                # the venv's interpreter links to the board's /usr/bin/python3
                assert os.readlink(target).startswith("/usr/bin/python3"), p
                continue
            assert target.exists(), f"{f.name}: {p} does not exist in the installed tree"
        for state in words(unit, "Service", "StateDirectory"):
            assert (d / "var/lib" / state).is_dir(), state
        assert s.get("ExecStart"), f.name


def test_upgrade_keeps_the_config_rollback_and_uninstall(bundle, tmp_path):
    d = tmp_path / "root"
    run_install(bundle, d)
    config = d / "etc/remora/remora.toml"
    config.write_text(config.read_text().replace('namespace = "follower"', 'namespace = "board1"'))
    (d / "var/lib/remora/flights/flight-1.mcap").write_bytes(b"log")

    newer = tmp_path / "bundle-next"
    shutil.copytree(bundle, newer, symlinks=True)
    (newer / "VERSION").write_text("9.9.9\n")
    run_install(newer, d)
    opt = d / "opt/remora"
    assert os.readlink(opt / "current") == "releases/9.9.9"
    assert os.readlink(opt / "previous") == f"releases/{VERSION}"
    assert 'namespace = "board1"' in config.read_text(), "the operator's config was overwritten"
    assert (d / "etc/remora/remora.toml.new").read_bytes() == (DEPLOY / "remora.toml").read_bytes()

    run_install(newer, d, "--rollback")
    assert os.readlink(opt / "current") == f"releases/{VERSION}"
    assert os.readlink(opt / "previous") == "releases/9.9.9"

    run_install(bundle, d, "--uninstall")
    assert not opt.exists()
    assert not list((d / "etc/systemd/system").glob("remora*"))
    assert not (d / "usr/local/bin/remora").exists()
    assert config.exists() and (d / "var/lib/remora/flights/flight-1.mcap").exists()

    run_install(bundle, d, "--uninstall", "--purge")
    assert not (d / "etc/remora").exists() and not (d / "var/lib/remora").exists()
    left = sorted(str(p.relative_to(d)) for p in d.rglob("*") if "remora" in p.name)
    assert left == [], left


def test_a_bundle_for_another_architecture_is_refused_on_this_machine(bundle, tmp_path):
    """Without DESTDIR, install.sh acts on the machine: an aarch64 bundle on x86_64 stops first."""
    env = {k: v for k, v in os.environ.items() if k != "DESTDIR"}
    env["PREFIX"] = str(tmp_path / "opt")  # even if the check failed, nothing lands in /opt
    proc = subprocess.run([bundle / "install.sh", "--no-start"], env=env, capture_output=True,
                          text=True)
    assert proc.returncode != 0
    assert "this bundle is for aarch64" in proc.stderr or "run as root" in proc.stderr
    assert not (tmp_path / "opt").exists()

"""The Debian package's metadata agrees with the code: one version, and the unit's files exist."""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

import pytest

import darwind
from darwind.cli import main

REPO = Path(__file__).resolve().parents[2]
DEBIAN = REPO / ".ci" / "debian"


def test_the_installed_metadata_has_the_version_of_the_source():
    """pyproject reads darwind/__init__.py; a stale install would report another version."""
    assert importlib.metadata.version("darwind") == darwind.__version__


def test_darwind_version_prints_it(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"darwind {darwind.__version__}"


def test_the_version_is_a_plain_release_dpkg_sorts_as_pip_does():
    """0.2.0rc1 sorts after 0.2.0 for dpkg (it would need 0.2.0~rc1); .ci/deb.sh refuses it."""
    assert re.fullmatch(r"[0-9]+(\.[0-9]+)*", darwind.__version__)


def test_the_readme_installs_the_current_version():
    assert f"sudo apt install ./darwind_{darwind.__version__}_all.deb" in (
        REPO / "README.md").read_text(encoding="utf-8")


def test_the_files_the_unit_names_are_the_ones_the_package_provides():
    unit = (REPO / "systemd" / "darwind.service").read_text(encoding="utf-8")
    (exec_start,) = re.findall(r"^ExecStart=(.*)$", unit, flags=re.M)
    argv = exec_start.split()
    config = argv[argv.index("--config") + 1]
    calibration = argv[argv.index("--calibration") + 1]
    assert argv[0] == "/usr/bin/darwind"  # where dh-python installs the console script
    installed = (DEBIAN / "darwind.install").read_text(encoding="utf-8").split()
    assert "debian/daemon.yaml" in installed
    assert f"{Path(config).parent.relative_to('/')}/" in installed
    assert Path(config).name == "daemon.yaml"
    postinst = (DEBIAN / "darwind.postinst").read_text(encoding="utf-8")
    assert f"CALIBRATION={calibration}\n" in postinst


def test_the_conffile_is_a_valid_overlay_of_the_daemon_defaults():
    """Shipped with comments only, it must load as a (empty) set of overrides."""
    from darwind.config import load_config
    assert load_config(DEBIAN / "daemon.yaml") == load_config()

"""The plugin registry: entry points, third-party plugins, conflicts, broken plugins."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from csfc_core.contracts import hookspecs
from csfc_core.contracts.errors import PluginConflictError, PluginError
from csfc_core.contracts.kinds import KINDS
from csfc_core.contracts.registry import PluginLoadWarning, Registry

DEMO = Path(__file__).parent / "demo_plugin" / "csfc_demo_plugin"


def install_demo(site: Path, entry_points: dict[str, str], dist: str = "csfc-demo-plugin") -> Path:
    """Install the demo package with the given entry points into ``site``, as pip would
    (a package folder plus a ``.dist-info`` with ``entry_points.txt``)."""
    site.mkdir(parents=True, exist_ok=True)
    if not (site / DEMO.name).exists():
        shutil.copytree(DEMO, site / DEMO.name)
    info = site / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[csfc.plugins]\n{lines}")
    return site


@pytest.fixture
def site(tmp_path, monkeypatch):
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    yield folder
    for name in [m for m in sys.modules if m.startswith("csfc_demo_plugin")]:
        del sys.modules[name]


def test_builtins_are_registered_through_entry_points():
    registry = Registry.from_entry_points()
    listing = registry.as_json()
    assert set(listing) == set(KINDS)
    assert "expression" in registry.names("surface")
    assert {"unimodal", "pocket", "blade"} <= set(registry.names("example"))
    # Built-ins come from the csfc distribution's own entry points, not a list in the core.
    assert registry.get("surface", "expression").package == "csfc"
    for kind in listing:
        for item in listing[kind]:
            assert set(item) == {"name", "description", "module"}
            assert item["description"].strip(), f"{kind} plugin {item['name']} has no description"


def test_third_party_plugin_is_listed(site):
    install_demo(site, {"demo": "csfc_demo_plugin.plugin"})
    registry = Registry.from_entry_points()
    reg = registry.get("path", "demo-order")
    assert reg.package == "csfc-demo-plugin"
    assert reg.module == "csfc_demo_plugin.plugin"
    assert registry.get("example", "demo-job").module == "csfc_demo_plugin.plugin"


def test_third_party_plugin_in_cli_json(tmp_path):
    site = install_demo(tmp_path / "site", {"demo": "csfc_demo_plugin.plugin"})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(
        [sys.executable, "-m", "csfc_core", "plugins", "--json"], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    listing = json.loads(proc.stdout)
    assert {"name": "demo-order", "description": "Visits grid nodes in storage order (registry test plugin).",
            "module": "csfc_demo_plugin.plugin"} in listing["path"]
    assert any(item["name"] == "expression" for item in listing["surface"])


def test_same_kind_and_name_is_an_error_naming_both_packages(site):
    install_demo(site, {"clash": "csfc_demo_plugin.clash"})
    with pytest.raises(PluginConflictError) as info:
        Registry.from_entry_points()
    message = str(info.value)
    assert "csfc-demo-plugin" in message and "csfc " in message + " " and "'expression'" in message


def test_conflict_is_a_clean_cli_error(site, cli):
    import csfc_core.contracts.registry as registry_module

    install_demo(site, {"clash": "csfc_demo_plugin.clash"})
    registry_module._default = None
    try:
        result = cli("plugins", "--json")
    finally:
        registry_module._default = None
    assert result.code == 2
    assert result.err.startswith("error: ") and "csfc-demo-plugin" in result.err
    assert "Traceback" not in result.err


def test_broken_plugin_is_skipped_with_a_warning(site):
    install_demo(site, {"broken": "csfc_demo_plugin.broken", "demo": "csfc_demo_plugin.plugin"})
    with pytest.warns(PluginLoadWarning, match="csfc-demo-plugin:broken"):
        registry = Registry.from_entry_points()
    assert "demo-order" in registry.names("path")
    assert "expression" in registry.names("surface")
    assert any("broken" in s for s in registry.skipped)


def test_broken_plugin_keeps_cli_working(tmp_path):
    site = install_demo(tmp_path / "site", {"broken": "csfc_demo_plugin.broken"})
    env = dict(os.environ, PYTHONPATH=str(site))
    proc = subprocess.run(
        [sys.executable, "-m", "csfc_core", "plugins", "--json"], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0
    assert "warning: plugin csfc-demo-plugin:broken skipped" in proc.stderr
    assert json.loads(proc.stdout)["surface"]


@pytest.mark.parametrize("module, hook, hint", [
    ("csfc_demo_plugin.misspelt", "csfc_register_path", "csfc_register_paths"),
    ("csfc_demo_plugin.unmarked", "csfc_register_grid", "csfc_register_grids"),
])
def test_misspelt_hook_is_an_error_naming_plugin_and_hook(site, module, hook, hint):
    install_demo(site, {"typo": module})
    with pytest.raises(PluginError) as info:
        Registry.from_entry_points()
    message = str(info.value)
    assert "csfc-demo-plugin:typo" in message and f"unknown hook {hook} " in message
    assert f"did you mean {hint}?" in message


def test_misspelt_hook_makes_csfc_plugins_exit_2(tmp_path):
    site = install_demo(tmp_path / "site", {"typo": "csfc_demo_plugin.misspelt"})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-m", "csfc_core", "plugins"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: plugin csfc-demo-plugin:typo")
    assert "csfc_register_path " in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("value, loaded", [(None, True), ("csfc-demo-plugin", True), ("other-dist", False), ("", False)])
def test_csfc_load_plugins_limits_the_distributions(site, monkeypatch, value, loaded):
    install_demo(site, {"demo": "csfc_demo_plugin.plugin"})
    if value is None:
        monkeypatch.delenv("CSFC_LOAD_PLUGINS", raising=False)
    else:
        monkeypatch.setenv("CSFC_LOAD_PLUGINS", value)
    registry = Registry.from_entry_points()
    assert ("demo-order" in registry.names("path")) is loaded
    assert "csfc" in registry.names("path") and "expression" in registry.names("surface")  # built-ins always


def test_csfc_load_plugins_keeps_a_broken_package_out(site, monkeypatch):
    install_demo(site, {"typo": "csfc_demo_plugin.misspelt"})
    monkeypatch.setenv("CSFC_LOAD_PLUGINS", "csfc")
    assert "csfc" in Registry.from_entry_points().names("path")


def test_unknown_plugin_lists_the_available_ones():
    registry = Registry.from_entry_points()
    with pytest.raises(Exception, match="available: .*expression"):
        registry.get("surface", "nurbz")


def test_every_hook_is_documented():
    """Like datasette: a hook without documentation fails the suite."""
    hooks = [name for name in dir(hookspecs) if name.startswith("csfc_")]
    assert set(hooks) == {kind.hook for kind in KINDS.values()}
    for name in hooks:
        doc = getattr(hookspecs, name).__doc__ or ""
        assert len(doc.strip()) > 40, f"hook {name} lacks documentation"


def test_every_builtin_plugin_is_documented():
    registry = Registry.from_entry_points()
    for kind in KINDS:
        for reg in registry.registrations(kind):
            target = reg.load()
            if kind == "example":
                continue
            assert (target.__doc__ or "").strip(), f"{kind} plugin {reg.name} has no docstring"
            for option in target.options.options:
                assert option.doc.strip(), f"{kind} plugin {reg.name}: option {option.name} has no doc"

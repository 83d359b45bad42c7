"""The ROS packaging, checked statically (no rosdep, no `launch` package here).

- launch/glider_adcp_nav.launch.py: parsed (the `launch` package has no wheel), every
  executable it starts is a console script of setup.py, every argument it reads is
  declared (and every declared one used), its parameter files are shipped and hold
  valid settings, and setup.py installs it;
- config/sros2/policy.xml: allows each node exactly the topics it uses;
- package.xml: every dependency is a rosdep key of test/data/rosdep_keys.txt; its
  license matches setup.py's and the LICENSE file.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET

from conftest import REPO_ROOT

LAUNCH = REPO_ROOT / "launch" / "glider_adcp_nav.launch.py"


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, "id", getattr(n.func, "attr", None)) == name]


def _kwarg(call, key):
    for kw in call.keywords:
        if kw.arg == key:
            return kw.value
    return None


def _console_scripts() -> set[str]:
    text = (REPO_ROOT / "setup.py").read_text()
    return set(re.findall(r'"([\w-]+) = glider_adcp_nav[\w.]*:main"', text))


def test_launch_file_starts_only_installed_executables_with_declared_arguments():
    tree = ast.parse(LAUNCH.read_text())
    nodes = _calls(tree, "Node")
    executables = {_kwarg(n, "executable").value for n in nodes}
    assert executables == {"estimator_node", "postdive_node", "onboard_node"}
    assert executables <= _console_scripts()
    for node in nodes:
        assert _kwarg(node, "package").id == "PACKAGE"
        assert _kwarg(node, "namespace") is not None, "every node takes the namespace"
    assert re.search(r'PACKAGE = "glider_adcp_nav"', LAUNCH.read_text())
    declared = {c.args[0].value for c in _calls(tree, "DeclareLaunchArgument")}
    used = {c.args[0].value for c in _calls(tree, "LaunchConfiguration")}
    assert declared == used
    assert {"namespace", "use_sim_time", "estimator_params", "postdive_params",
            "one_process", "start_estimator", "start_postdive"} <= declared
    defaults = [c.args[1] for c in _calls(tree, "join") if len(c.args) == 2
                and isinstance(c.args[1], ast.Constant) and c.args[1].value.endswith(".yaml")]
    assert len(defaults) == 2
    for default in defaults:
        assert (REPO_ROOT / "config" / default.value).is_file(), default.value


def test_launch_parameter_files_hold_valid_node_settings():
    from glider_adcp_nav.nodes.params import config_from_params, node_param_files

    for name, (_title, sections) in node_param_files().items():
        for prefix, cls in sections:
            config_from_params(REPO_ROOT / "config" / name, cls, prefix)


def test_setup_installs_the_launch_and_config_files():
    text = (REPO_ROOT / "setup.py").read_text()
    assert '"/launch", glob("launch/*.launch.py")' in text
    assert '"/config", glob("config/*.yaml")' in text


def test_package_xml_uses_only_rosdep_keys_and_matches_the_license():
    keys = {line.strip() for line in (REPO_ROOT / "test" / "data" / "rosdep_keys.txt")
            .read_text().splitlines() if line.strip() and not line.startswith("#")}
    root = ET.parse(REPO_ROOT / "package.xml").getroot()
    depends = [e.text.strip() for e in root if e.tag.endswith("depend")]
    assert depends and set(depends) <= keys, set(depends) - keys
    assert "python3-mcap" not in depends
    for needed in ("rcl_interfaces", "std_srvs", "python3-rosbags-pip", "launch_ros"):
        assert needed in depends
    assert root.find("license").text == "BSD-3-Clause"
    assert 'license="BSD-3-Clause"' in (REPO_ROOT / "setup.py").read_text()
    license_text = (REPO_ROOT / "LICENSE").read_text()
    assert license_text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder" in license_text


def test_readme_vehicle_section_shows_the_launch_and_the_isolation():
    readme = (REPO_ROOT / "README.md").read_text()
    for text in ("rosdep install", "colcon build", "source install/setup.bash",
                 "ros2 launch glider_adcp_nav glider_adcp_nav.launch.py",
                 "ros2 run glider_adcp_nav", "ROS_DOMAIN_ID",
                 "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        assert text in readme, text


def test_the_sros2_policy_allows_what_the_nodes_use():
    """config/sros2/policy.xml against the nodes' own topic lists: under Enforce a topic
    left out is silently cut (it lacked `datum`, and the post-dive node then laid its
    path in its own first fix's frame, a different map from the odometry's)."""
    from glider_adcp_nav.nodes import estimator_node, postdive_node
    from msg_adapters.topics import INPUT_STREAMS

    root = ET.parse(REPO_ROOT / "config" / "sros2" / "policy.xml").getroot()

    def allowed(node, direction):
        profile = root.find(f".//profile[@node='{node}']")
        return {t.text for block in profile.findall(f"topics[@{direction}='ALLOW']")
                for t in block.findall("topic")}

    inputs = set(INPUT_STREAMS)
    assert allowed("estimator", "publish") == set(estimator_node.OUTPUTS)
    assert allowed("estimator", "subscribe") == inputs | {"prior_profile", "prior_handover"}
    assert allowed("postdive", "publish") == set(postdive_node.OUTPUTS)
    assert allowed("postdive", "subscribe") == inputs | {"datum"}

"""The README's and the docs' examples run as written: Python, YAML and command lines."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]


def blocks(language, pages=PAGES):
    return [b for page in pages for b in re.findall(rf"```{language}\n(.*?)```", page.read_text(), re.S)]


def indented_blocks(language, pages=PAGES):
    """Fenced blocks inside list items too (indented), their indent removed."""
    out = []
    for page in pages:
        for indent, body in re.findall(rf"^( *)```{language}\n(.*?)^ *```", page.read_text(), re.S | re.M):
            out.append("\n".join(line[len(indent):] for line in body.splitlines()) + "\n")
    return out


def test_readme_python_example_runs(capsys, tmp_path, monkeypatch):
    """The examples run in order in one namespace (the later ones use the earlier imports)."""
    monkeypatch.chdir(tmp_path)
    examples = blocks("python", [README])
    assert examples, "README has no Python example"
    namespace = {}
    for block in examples:
        exec(compile(block, "README.md", "exec"), namespace)
    printed = capsys.readouterr().out.split()
    assert float(printed[0]) > 0 and printed[1] == "converged"  # the mango estimate, N/mm, and its status


def test_the_python_page_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    page = ROOT / "docs" / "python.md"
    examples = blocks("python", [page])
    assert examples, "docs/python.md has no Python example"
    namespace = {}
    for block in examples:
        exec(compile(block, str(page), "exec"), namespace)


def test_readme_hardware_config_loads(tmp_path):
    from drake_leap.hardware import load_hardware_config

    (block,) = [b for b in indented_blocks("yaml") if "pressing_ids" in b]
    (tmp_path / "hand.yaml").write_text(block)
    config = load_hardware_config(tmp_path / "hand.yaml")
    config.validate()
    assert config.pressing_ids == [1, 2, 3] and config.current_limit_ma == 350


def test_readme_sweep_spec_expands(tmp_path):
    from drake_leap.analysis.spec import load_spec

    (block,) = [b for b in blocks("yaml") if "grid:" in b]
    (tmp_path / "spec.yaml").write_text(block)
    trials = load_spec(tmp_path / "spec.yaml")
    assert len(trials) == 3 * 2 * 20 and {t.object for t in trials} == {"lemon", "mango", "potato"}
    assert all(400.0 <= t.kp <= 1600.0 and t.duration_s == 4.0 for t in trials)


def test_readme_scenario_yaml_has_every_key_and_the_defaults(tmp_path):
    from dataclasses import fields

    from drake_leap.scenario import Scenario, load_scenario

    (block,) = [b for b in blocks("yaml") if "depth_mm" in b]
    keys = [line.split(":")[0] for line in block.splitlines() if line and not line.startswith("#")]
    assert keys == [f.name for f in fields(Scenario)]
    (tmp_path / "scenario.yaml").write_text(block)
    scenario = load_scenario(tmp_path / "scenario.yaml", Scenario(object="lemon", depth_mm=3.0))
    assert scenario == Scenario()
    scenario.validate()


def test_readme_command_lines_parse():
    """Every ``drake-leap`` line of the README's and the docs' shell blocks is accepted by the parser (its optional
    ``[...]`` parts left out, up to a redirection or a comment)."""
    import shlex

    from drake_leap.cli import make_parser as _make_parser

    parser, lines = _make_parser(), []
    for block in indented_blocks("sh"):
        for line in block.splitlines():
            line = re.sub(r"\[[^\]]*\]", " ", re.split(r"\s#|[>|]", line)[0]).strip()
            if line.startswith("drake-leap "):
                lines.append(line)
    assert len(lines) > 20
    for line in lines:
        try:
            parser.parse_args(shlex.split(line)[1:])
        except SystemExit:
            raise AssertionError(f"the README's command line is refused: {line}") from None

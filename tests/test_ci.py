"""CI proves the README's set-up: .ci/run runs exactly the README's test command."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("**Run the tests**")[1].split("```")[1].strip()
    commands = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert block in commands[-1], f"README: {block!r}\n.ci/run: {commands[-1]!r}"
    assert "ruff check ." in block and "python -m pytest" in block

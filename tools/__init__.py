"""The project's Python tools, one package: run them from the repository root as
modules, e.g. `python -m tools.convert_checkpoint`, `python -m tools.train`,
`python -m tools.reference.make_goldens` (requirements: tools/requirements.txt)."""

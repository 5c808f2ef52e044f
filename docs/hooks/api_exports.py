"""mkdocs hook: the API pages list vesselsim's public names from `vesselsim/__init__.py`.

A line `<!-- modules tuning a b -->` becomes one entry per module of the package `tuning`
(a file `tuning/NAME.py`, not private): `a` and `b` first, then the others by name, so a
new module shows up without editing the docs.

A page marks where names go with a line `<!-- exports .module .other -->` (keys of
`vesselsim._EXPORTS`); the hook replaces it with one mkdocstrings entry per exported name,
under a heading per module that renders the module's docstring. The line
`<!-- exports rest -->` takes every module no page names, so a newly exported module shows
up without editing the docs. Names are read from the source (no import), as griffe reads
the docstrings. A name griffe cannot collect (e.g. one bound by tuple unpacking) gets a
plain entry instead of a failing `:::`.

With `extra: {api_require_docstrings: true}` in mkdocs.yml, a public name without a
docstring is a warning (an error under `--strict`); otherwise it is logged at info level.
"""

from __future__ import annotations

import ast
import logging
import pathlib
import re

import griffe

log = logging.getLogger("mkdocs.hooks.api_exports")
MARK = re.compile(r"^<!-- exports (?P<keys>[^>]*) -->[ \t]*$", re.M)
MODULES = re.compile(r"^<!-- modules (?P<package>\w+)(?P<first>[^>]*) -->[ \t]*$", re.M)

_state: dict = {}


def _exports(root: pathlib.Path) -> dict[str, tuple[str, ...]]:
    tree = ast.parse((root / "vesselsim" / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            getattr(t, "id", None) == "_EXPORTS" for t in node.targets
        ):
            return ast.literal_eval(node.value)
    raise RuntimeError("vesselsim/__init__.py has no _EXPORTS")


def _lookup(package, path: str):
    try:
        obj = package[path]
        return obj.final_target if obj.is_alias else obj
    except Exception:  # not collected statically, or an alias griffe cannot resolve
        return None


def on_config(config):
    root = pathlib.Path(config.config_file_path).parent
    _state["root"] = root
    _state["exports"] = _exports(root)
    _state["package"] = griffe.load(
        "vesselsim", search_paths=[str(root)], resolve_aliases=True, resolve_external=False
    )
    return config


def on_files(files, config):
    """Which modules the pages name, so that `rest` takes the others."""
    claimed = set()
    for file in files.documentation_pages():
        text = pathlib.Path(file.abs_src_path).read_text(encoding="utf-8")
        for match in MARK.finditer(text):
            claimed.update(k for k in match["keys"].split() if k != "rest")
    unknown = claimed - set(_state["exports"])
    for key in sorted(unknown):
        log.warning("API pages name %r, which vesselsim._EXPORTS does not have", key)
    _state["claimed"] = claimed
    return files


def _entries(key: str) -> str:
    module = "vesselsim" + key
    package = _state["package"]
    require = _state.get("require", False)
    lines = [
        f"## `{module}`",
        "",
        f"::: {module}",
        "    options:",
        "      members: false",
        "      show_root_heading: false",
        "      show_root_toc_entry: false",
        "",
    ]
    for name in _state["exports"][key]:
        obj = _lookup(package, f"{key[1:]}.{name}")
        if obj is None or not obj.docstring or not obj.docstring.value.strip():
            (log.warning if require else log.info)(
                "vesselsim.%s (from %s) has no docstring", name, module
            )
        if obj is None:
            lines += [f"### `{name}`", "", f"`vesselsim.{name}`, defined in `{module}`.", ""]
        else:
            lines += [f"::: {module}.{name}", ""]
    return "\n".join(lines)


def on_page_markdown(markdown, page, config, files):
    _state["require"] = bool(config.extra.get("api_require_docstrings", False))

    def replace(match):
        keys = match["keys"].split()
        if keys == ["rest"]:
            keys = [k for k in _state["exports"] if k not in _state["claimed"]]
            if not keys:
                return "Every exported module is documented on the pages above."
        return "\n\n".join(_entries(k) for k in keys if k in _state["exports"])

    def modules(match):
        package = match["package"]
        found = sorted(
            f.stem for f in (_state["root"] / package).glob("*.py") if not f.stem.startswith("_")
        )
        first = [m for m in match["first"].split() if m in found]
        order = first + [m for m in found if m not in first]
        return "\n\n".join(
            f"::: {package}.{m}\n    options:\n      heading_level: 2" for m in order
        )

    return MODULES.sub(modules, MARK.sub(replace, markdown))

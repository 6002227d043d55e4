"""MkDocs hooks (``hooks:`` in mkdocs.yml): the generated pages, made at every build.

``on_config`` lists the generated source pages in the navigation; ``on_files`` adds the pages of
``docs/scripts/gen_reference.py`` (CLI, wire contract, summary.json, source files) to the site
without writing them into ``docs/``; ``on_page_markdown`` puts the scenario field tables in
place of their marker in the scenario guide.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from mkdocs.structure.files import File, Files


def _load(name: str) -> ModuleType:
    """A sibling script as a module (docs/scripts is not a package)."""
    if name in sys.modules:
        return sys.modules[name]
    path = Path(__file__).with_name(f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def on_config(config: Any) -> Any:
    """List the generated source pages under Reference → Source code in the navigation."""
    gen = _load("gen_reference")
    entries = [{path: gen.source_page_path(path)} for path in gen.SOURCE_FILES]
    for item in config["nav"] or []:
        if isinstance(item, dict) and "Reference" in item:
            item["Reference"].append({"Source code": entries})
            break
    return config


def on_files(files: Files, config: Any) -> Files:
    gen = _load("gen_reference")
    for src_uri, make in gen.pages().items():
        files.append(File.generated(config, src_uri, content=make()))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    gen = _load("gen_reference")
    if gen.SCENARIO_MARKER in markdown:
        markdown = markdown.replace(gen.SCENARIO_MARKER, gen.scenario_fields())
    return markdown

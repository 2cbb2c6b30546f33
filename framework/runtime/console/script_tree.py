"""The script as a tree for the page, and how a ``StepStarted`` event finds its node.

The tree is plain JSON the host builds once from the loaded script (:func:`script_tree`)::

    {"name": "job_interview", "file": "activity_scripts/job_interview.yaml",
     "sections": [
       {"title": "steps", "children": [NODE, ...]},
       {"title": "handlers", "children": [NODE, ...]},      # kind "handler"
       {"title": "activities", "children": [NODE, ...]}]}   # kind "activity"

    NODE = {"id": "n7", "kind": "ask", "file": "activity_scripts/job_interview.yaml", "line": 52,
            "label": "ask \"{question}\" (round; timeout 90 s)",   # = StepStarted.detail
            "text": "...",            # only when it differs from label: the step's summary
            "children": [NODE, ...]}  # nested steps; branches are "group" nodes ("then", "else",
                                      # "on_timeout", "steps of x.yaml") that are never matched

``label`` is exactly what the planner puts into ``StepStarted.detail`` (the step's ``name:`` or
its summary), so a ``StepStarted(kind, line, detail)`` is matched on ``(kind, line, label)``,
falling back to ``(kind, line)``. One key can name several nodes (a file included twice, or
two files with the same step on the same line - ``StepStarted`` does not carry the file); then
the node that follows the last highlighted one in document order wins, which follows the
script's flow through repeated includes (``StepStarted`` carries no file, so this is the
one ambiguity left).

Without a script (a replayed log whose script is not at hand), :func:`flat_tree` lists the
distinct steps of the log's ``StepStarted`` events by line.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

#: Safety limits: a tree bigger than this is cut (the page stays responsive).
MAX_NODES = 5000
MAX_DEPTH = 40

Node = dict[str, Any]


class _Builder:
    def __init__(self) -> None:
        self.n = 0

    def _id(self) -> str:
        self.n += 1
        return f"n{self.n}"

    def node(
        self, kind: str, file: str, line: int, label: str, text: str = "", children: list[Node] | None = None
    ) -> Node:
        out: Node = {
            "id": self._id(),
            "kind": kind,
            "file": file,
            "line": int(line),
            "label": label,
            "children": children or [],
        }
        if text and text != label:
            out["text"] = text
        return out

    def steps(self, steps: Iterable[Any], depth: int) -> list[Node]:
        out: list[Node] = []
        for step in steps:
            if self.n >= MAX_NODES or depth > MAX_DEPTH:
                break
            out.append(self.step(step, depth))
        return out

    def step(self, step: Any, depth: int) -> Node:
        loc = step.loc
        summary = str(step.summary())
        label = str(step.label or summary)
        node = self.node(
            str(step.kind), str(getattr(loc, "file", "")), int(getattr(loc, "line", 0)), label, summary
        )
        groups: list[tuple[str, list[Any]]] = list(step.children())
        if len(groups) == 1 and groups[0][0] in ("then", "steps"):
            node["children"] = self.steps(groups[0][1], depth + 1)
        else:
            for title, kids in groups:
                group = self.node("group", node["file"], node["line"], str(title))
                group["children"] = self.steps(kids, depth + 1)
                node["children"].append(group)
        return node


def script_tree(script: Any) -> dict[str, Any]:
    """The tree JSON of a loaded activity script (see the module docs).

    ``script`` is the framework's ``ActivityScript`` (duck-typed: ``name``, ``file``,
    ``steps``, ``handlers``, ``activities``; steps with ``kind``, ``loc``, ``label``,
    ``summary()`` and ``children()``).
    """
    b = _Builder()
    file = str(getattr(script, "file", ""))
    sections = [{"title": "steps", "children": b.steps(script.steps, 0)}]
    handlers = [
        b.node("handler", str(h.loc.file), int(h.loc.line), str(h.summary()), children=b.steps(h.steps, 1))
        for h in getattr(script, "handlers", [])
    ]
    if handlers:
        sections.append({"title": "handlers", "children": handlers})
    activities = []
    for a in dict(getattr(script, "activities", {}) or {}).values():
        params = dict(getattr(a, "params", {}) or {})
        title = f"{a.name}({', '.join(params)})" if params else str(a.name)
        kids = b.steps(a.steps, 1)
        activities.append(b.node("activity", str(a.loc.file), int(a.loc.line), title, children=kids))
    if activities:
        sections.append({"title": "activities", "children": activities})
    return {"name": str(getattr(script, "name", "")), "file": file, "sections": sections}


def flat_tree(steps: Iterable[tuple[str, int, str]], name: str = "", file: str = "") -> dict[str, Any]:
    """A one-level tree of distinct ``(kind, line, detail)`` steps, by line (no script at hand)."""
    b = _Builder()
    seen = sorted(set(steps), key=lambda s: (s[1], s[0], s[2]))[:MAX_NODES]
    nodes = [b.node(kind, file, line, detail) for kind, line, detail in seen]
    return {
        "name": name,
        "file": file,
        "flat": True,
        "sections": [{"title": "steps seen in the log", "children": nodes}],
    }


class StepMatcher:
    """Finds the tree node of a ``StepStarted`` event (see the module docs)."""

    def __init__(self, tree: Mapping[str, Any] | None) -> None:
        self._exact: dict[tuple[str, int, str], list[tuple[int, str]]] = {}
        self._loose: dict[tuple[str, int], list[tuple[int, str]]] = {}
        self._parents: dict[str, list[str]] = {}
        self._last = -1
        self.size = 0
        if tree:
            order = 0
            for section in tree.get("sections", []):
                stack: list[tuple[Mapping[str, Any], list[str]]] = [
                    (n, []) for n in reversed(section.get("children", []))
                ]
                while stack:
                    node, ancestors = stack.pop()
                    nid = str(node.get("id"))
                    self._parents[nid] = ancestors
                    if node.get("kind") not in ("group", "handler", "activity"):
                        kind, line = str(node.get("kind")), int(node.get("line", 0))
                        label = str(node.get("label", ""))
                        self._exact.setdefault((kind, line, label), []).append((order, nid))
                        self._loose.setdefault((kind, line), []).append((order, nid))
                    order += 1
                    kids = node.get("children", [])
                    stack.extend((k, [*ancestors, nid]) for k in reversed(kids))
            self.size = order

    def match(self, kind: str, line: int, detail: str) -> tuple[str | None, list[str]]:
        """``(node id, ancestor ids from the root)``, or ``(None, [])`` when nothing matches."""
        cands = self._exact.get((kind, line, detail)) or self._loose.get((kind, line))
        if not cands:
            return None, []
        order, nid = cands[0]
        if len(cands) > 1:
            later = [c for c in cands if c[0] > self._last]
            if later:
                order, nid = later[0]
        self._last = order
        return nid, list(self._parents.get(nid, []))

    def reset(self) -> None:
        """Forget the last match (a new talk starts at the top)."""
        self._last = -1

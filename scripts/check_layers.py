#!/usr/bin/env python3
"""No import circle in src/: within every folder, the modules beside each other (files and
subfolders; the folder's own mod.rs is its face, not a sibling) import one another in one
direction only. Prints each circle and exits 1 if there is one.

An edge A -> B is any path `crate::...` or `super::...` in a file of A that names an item of
B. Run: scripts/check_layers.py [src] [--edges] (--edges also prints every edge)
"""
import re
import sys
from pathlib import Path

args = [a for a in sys.argv[1:] if not a.startswith("--")]
root = Path(args[0] if args else Path(__file__).resolve().parent.parent / "src")


def module_of(path: Path) -> tuple:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "mod" or (len(parts) == 1 and parts[0] in ("lib", "main")):
        parts = parts[:-1]
    return tuple(parts)


files = {module_of(p): p for p in root.rglob("*.rs")}
modules = set(files)
# A module path with a folder of its own and an `x.rs` beside it (2018 style) is one module.
path_re = re.compile(r"\b(crate|super)((?:::\w+)+)")
group_re = re.compile(r"\b(crate|super)((?:::\w+)*)::\{([^;]*?)\};", re.S)


def strip_comments(text: str) -> str:
    text = re.sub(r"//[^\n]*", "", text)
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def resolve(me: tuple, head: str, rest: list) -> tuple:
    if head == "crate":
        base = []
    else:
        base = list(me[:-1]) if files[me].name != "mod.rs" or True else list(me)
        # `super` of a file module a/b.rs or a/b/mod.rs is a.
        base = list(me[:-1])
        while rest and rest[0] == "super":
            base = base[:-1]
            rest = rest[1:]
    parts = base + rest
    # the longest prefix that is a module
    for n in range(len(parts), -1, -1):
        if tuple(parts[:n]) in modules:
            return tuple(parts[:n])
    return ()


edges = {}
for me, path in files.items():
    text = strip_comments(path.read_text())
    targets = set()
    for m in group_re.finditer(text):
        head, prefix, inner = m.group(1), m.group(2), m.group(3)
        pre = [p for p in prefix.split("::") if p]
        for item in re.split(r",", inner):
            item = item.strip()
            if not item:
                continue
            names = [p for p in re.split(r"::", re.sub(r"[{}]", "", item).split(" as ")[0]) if p]
            # nested groups: keep the first path segment chain
            targets.add(resolve(me, head, pre + names[:1] + names[1:2]))
    for m in path_re.finditer(text):
        targets.add(resolve(me, m.group(1), [p for p in m.group(2).split("::") if p]))
    edges[me] = {t for t in targets if t != me}


def sibling(a: tuple, b: tuple):
    """The two siblings under the deepest common folder that contain a and b, or None."""
    n = 0
    while n < min(len(a), len(b)) and a[n] == b[n]:
        n += 1
    if n == len(a) or n == len(b):
        return None  # one contains the other: a child using its parent's face, or the reverse
    return a[: n + 1], b[: n + 1]


graph = {}
why = {}
for a, ts in edges.items():
    for b in ts:
        s = sibling(a, b)
        if s:
            graph.setdefault(s[0], set()).add(s[1])
            why.setdefault(s, []).append(f"{files[a].relative_to(root.parent)} -> {'::'.join(b) or 'crate'}")

# circles: strongly connected components of more than one node
index, low, on, stack, sccs, counter = {}, {}, set(), [], [], [0]


def strong(v):
    index[v] = low[v] = counter[0]
    counter[0] += 1
    stack.append(v)
    on.add(v)
    for w in graph.get(v, ()):
        if w not in index:
            strong(w)
            low[v] = min(low[v], low[w])
        elif w in on:
            low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        comp = []
        while True:
            w = stack.pop()
            on.discard(w)
            comp.append(w)
            if w == v:
                break
        if len(comp) > 1:
            sccs.append(comp)


sys.setrecursionlimit(10000)
for v in list(graph):
    if v not in index:
        strong(v)
for comp in sccs:
    names = sorted("::".join(c) for c in comp)
    print("import circle:", " <-> ".join(names))
    for a in comp:
        for b in comp:
            for line in sorted(set(why.get((a, b), [])))[:4]:
                print("   ", line)
if "--edges" in sys.argv:
    for a in sorted(edges):
        print("::".join(a), "->", ", ".join(sorted("::".join(b) for b in edges[a])))
if sccs:
    sys.exit(1)
print(f"no import circle among {len(files)} modules")

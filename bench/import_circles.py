#!/usr/bin/env python3
"""Finds circles of `use crate::..`/`super::..` imports between the modules of
each crate of the workspace (a module that imports another which, through
others, imports it back). Prints each circle and exits 1 if any; a child
module naming its own parent's items through `super::` counts too.

Usage: import_circles.py [ROOT]   (ROOT: the workspace, default '.')"""
import os
import re
import sys

root = sys.argv[1] if len(sys.argv) > 1 else '.'
USE = re.compile(r'\b(crate|super)((?:::\w+)*)(?:::\{([^}]*)\})?')


def modules(src):
    """Module path (tuple) -> file, for one crate's src/."""
    out = {}
    for d, dirs, files in os.walk(src):
        dirs[:] = [x for x in dirs if x != 'bin']
        for f in files:
            if not f.endswith('.rs'):
                continue
            rel = os.path.relpath(os.path.join(d, f), src)[:-3].split(os.sep)
            if rel[-1] in ('lib', 'main', 'mod'):
                rel = rel[:-1]
            out[tuple(rel)] = os.path.join(d, f)
    return out


def code(path):
    text = open(path, errors='replace').read()
    text = text.split('#[cfg(test)]')[0]          # tests may use anything
    return re.sub(r'//[^\n]*', '', text)


def edges(mods):
    graph = {m: set() for m in mods}
    for m, path in mods.items():
        found = []
        for kind, rest, group in USE.findall(code(path)):
            heads = [g.strip() for g in group.split(',') if g.strip()] if group else ['']
            for head in heads:
                found.append((kind, (rest + '::' + head).strip(':')))
        for kind, rest in found:
            parts = [p for p in rest.split('::') if p and p != 'self']
            base = () if kind == 'crate' else m[:-1]
            if kind == 'super' and path.endswith(('mod.rs', 'lib.rs')):
                base = m[:-1]
            while parts and parts[0] == 'super':
                base, parts = base[:-1], parts[1:]
            target = base
            for p in parts:
                if target + (p,) in mods:
                    target = target + (p,)
                else:
                    break
            if target != m and target in mods and target != ():
                graph[m].add(target)
    return graph


def circles(graph):
    found, state, stack = [], {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for t in sorted(graph[n]):
            if state.get(t) == 1:
                found.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return found


bad = 0
for d, dirs, files in os.walk(root):
    dirs[:] = [x for x in dirs if x not in ('target', '.git', 'node_modules', 'firmware')]
    if 'Cargo.toml' in files and os.path.isdir(os.path.join(d, 'src')):
        for c in circles(edges(modules(os.path.join(d, 'src')))):
            bad += 1
            print(f"{d}: " + ' -> '.join('::'.join(m) for m in c))
print(f"import circles: {bad}")
sys.exit(1 if bad else 0)

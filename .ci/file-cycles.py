"""File-level dependency cycles inside each crate (issue 17: "no cycle between files").

An edge A -> B when file A names, through a `use crate::…`/`use super::…` or a `crate::…`/
`super::…` path, an item that file B defines, or uses in its own body an item it re-exports
from B. Re-exports alone, `mod` lines and comments are not uses. Approximate by design: a name
defined in more than one file of a crate is skipped. Exits 1 when a cycle is found.

    python3 .ci/file-cycles.py [ROOT]"""
import re, os, sys, itertools, glob
root = sys.argv[1] if len(sys.argv) > 1 else '.'
crates = [d for d in glob.glob(f'{root}/crates/*') + glob.glob(f'{root}/services/*') if os.path.isdir(d + '/src')]
DEF = re.compile(r'^\s*(?:pub(?:\([^)]*\))?\s+)?(?:async\s+)?(?:const\s+fn|unsafe\s+fn|fn|struct|enum|trait|type|const|static|macro_rules!)\s+(\w+)', re.M)
USE = re.compile(r'\buse\s+((?:crate|super)(?:::\w+)*)(?:::\{([^;]*)\}|::(\w+))?\s*(?:as\s+\w+)?;', re.S)
PATH = re.compile(r'\b(?:crate|super)(?:::\w+)+')
total = 0
for c in sorted(crates):
    files = [f for f in glob.glob(c + '/src/**/*.rs', recursive=True)]
    defs = {}
    for f in files:
        txt = open(f).read()
        txt = re.sub(r'#\[cfg\(test\)\]\s*mod tests\s*\{.*', '', txt, flags=re.S)
        for n in DEF.findall(txt):
            defs.setdefault(n, set()).add(f)
    edges = {f: set() for f in files}
    for f in files:
        txt = open(f).read()
        txt = re.sub(r'#\[cfg\(test\)\]\s*mod tests\s*\{.*', '', txt, flags=re.S)
        txt = re.sub(r'//[^\n]*', '', txt)  # comments and doc links are not uses
        reexp = set()
        for m in re.finditer(r'^\s*pub\s+use\s+(\w+)::(?:\{([^;]*)\}|(\w+))\s*;', txt, flags=re.M):
            if m.group(1) in ('crate', 'super', 'self'):
                continue
            for part in re.split(r'[,\s{}]+', m.group(2) or m.group(3) or ''):
                if part:
                    reexp.add(part.split('::')[-1])
        body = re.sub(r'^\s*pub\s+use\s+[^;]*;', '', txt, flags=re.M)  # re-exports are not uses
        body = re.sub(r'^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+\w+\s*;', '', body, flags=re.M)
        # ... unless the file itself uses what it re-exports from a child module
        reexp_used = {n for n in reexp if re.search(r'\b' + re.escape(n) + r'\b', body)}
        names = set()
        for m in USE.finditer(body):
            if m.group(2):
                for part in re.split(r'[,\s{}]+', m.group(2)):
                    part = part.split('::')[-1]
                    if part and part not in ('self', '*', 'as'):
                        names.add(part)
            elif m.group(3):
                names.add(m.group(3))
            else:
                names.add(m.group(1).split('::')[-1])
        for m in PATH.finditer(body):
            # the item a path names is its last segment (the others are modules)
            names.add(m.group(0).split('::')[-1])
        names |= reexp_used
        for n in names:
            where = defs.get(n, set())
            if len(where) == 1:
                (g,) = where
                if g != f and not n[0].islower() or (g != f and n in names and os.path.basename(g) != 'mod.rs' and False):
                    edges[f].add(g)
                elif g != f:
                    edges[f].add(g)
    # mod declarations are structure, not uses: drop edges to a file only for the `mod` name
    # cycles via Tarjan
    index = {}; low = {}; st = []; on = set(); sccs = []; i = [0]
    sys.setrecursionlimit(10000)
    def sc(v):
        index[v] = low[v] = i[0]; i[0] += 1; st.append(v); on.add(v)
        for w in edges[v]:
            if w not in index:
                sc(w); low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = st.pop(); on.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: sccs.append(comp)
    for v in files:
        if v not in index: sc(v)
    for comp in sccs:
        total += 1
        rel = [os.path.relpath(x, root) for x in comp]
        print('cycle:', ' <-> '.join(sorted(rel)))
        for a in comp:
            for b in edges[a]:
                if b in comp:
                    print('   ', os.path.relpath(a, root), '->', os.path.relpath(b, root))
print(f'{total} cycle(s) between files')
sys.exit(1 if total else 0)

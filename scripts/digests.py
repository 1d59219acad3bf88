#!/usr/bin/env python3
"""Digests of the JSON answers of the shared shapes and of bumper_block (both steps modes).

Usage: scripts/digests.py [--bin target/debug/quadmesh] [--out FILE]

For each case the CLI (`quadmesh mesh CASE -o X.json`, the library call the service makes) writes the answer;
two SHA-256 digests are printed per case:
  mesh    - everything a user meshes with: name, vertices, quads, boundary, steps, quality, and the algorithm
            that produced it (bit for bit: floats as the shortest repr that round-trips);
  answer  - the whole answer except `timings_ms` (it also covers every diagnostic figure).
Two builds produce the same meshes when their `mesh` columns are equal; `--compare FILE` checks that.
"""
import argparse, hashlib, json, os, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cases(tmp):
    shapes = os.path.join(ROOT, "tests/data/shapes")
    for f in sorted(os.listdir(shapes)):
        if f.endswith(".json"):
            yield f[:-5], os.path.join(shapes, f)
    deform = os.path.join(ROOT, "tests/data/deform/bumper_block.json")
    for mode in ("optimize", "evaluate"):
        d = json.load(open(deform))
        d.setdefault("options", {})["steps_mode"] = mode
        p = os.path.join(tmp, f"bumper_block_{mode}.json")
        json.dump(d, open(p, "w"))
        yield f"bumper_block_{mode}", p


def digest(obj):
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/debug/quadmesh"))
    ap.add_argument("--out")
    ap.add_argument("--compare")
    a = ap.parse_args()
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in cases(tmp):
            out = os.path.join(tmp, name + ".out.json")
            r = subprocess.run([a.bin, "mesh", path, "-o", out], capture_output=True, text=True)
            if r.returncode != 0:
                lines.append(f"{name} error {digest(r.stderr)} {digest(r.stderr)}")
                continue
            ans = json.load(open(out))
            ans.pop("timings_ms", None)
            mesh = {k: ans.get(k) for k in ("name", "vertices", "quads", "boundary", "steps", "quality")}
            mesh["algorithm"] = ans.get("diagnostics", {}).get("algorithm")
            lines.append(f"{name} {mesh['algorithm']} {digest(mesh)} {digest(ans)}")
            print(lines[-1], flush=True)
    if a.out:
        open(a.out, "w").write("\n".join(lines) + "\n")
    if a.compare:
        old = {l.split()[0]: l.split() for l in open(a.compare) if l.strip() and not l.startswith("#")}
        bad = 0
        same_answer = sum(1 for l in lines if (o := old.get(l.split()[0])) and o[3] == l.split()[3])
        for l in lines:
            f = l.split()
            o = old.get(f[0])
            if o is None or o[2] != f[2]:
                print(f"DIFFERENT mesh: {f[0]} (before {o[2] if o else 'missing'}, now {f[2]})")
                bad += 1
        print(f"{len(lines) - bad} / {len(lines)} meshes identical to {a.compare}; "
              f"{same_answer} / {len(lines)} whole answers (diagnostics included, timings excluded)")
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()

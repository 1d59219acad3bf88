#!/usr/bin/env python3
"""Static checks of the container files (no Docker engine needed): YAML parses, the image runs as a non-root user,
compose and k8s set a read-only root filesystem, CPU and memory limits and probes on endpoints the spec has, every
QUADMESH_* variable is one the CLI reads, and the k8s grace period covers the longest job deadline."""
import json
import pathlib
import re
import sys

import yaml

root = pathlib.Path(__file__).resolve().parent.parent
errors = []


def need(cond, what):
    if not cond:
        errors.append(what)


cli_env = set(re.findall(r'env = "(QUADMESH_[A-Z_]+)"', (root / "src/main.rs").read_text()))
spec_paths = set(json.loads((root / "openapi/openapi.json").read_text())["paths"])

# Dockerfile
df = (root / "Dockerfile").read_text()
need(len(re.findall(r"(?m)^FROM ", df)) >= 2, "Dockerfile: multi-stage build")
need("cargo build --release --locked" in df, "Dockerfile: cargo build --release --locked")
need(re.search(r"(?m)^FROM debian:bookworm-slim", df), "Dockerfile: debian:bookworm-slim runtime")
need(re.search(r"(?m)^USER 10001", df), "Dockerfile: USER 10001")
need(re.search(r"(?m)^EXPOSE 8080", df), "Dockerfile: EXPOSE 8080")
need("QUADMESH_LISTEN=0.0.0.0:8080" in df, "Dockerfile: ENV QUADMESH_LISTEN=0.0.0.0:8080")
need('HEALTHCHECK' in df and '"quadmesh", "health"' in df, "Dockerfile: HEALTHCHECK quadmesh health")
need('ENTRYPOINT ["quadmesh"]' in df and 'CMD ["serve"]' in df, "Dockerfile: entrypoint quadmesh serve")
for v in re.findall(r"(QUADMESH_[A-Z_]+)=", df):
    need(v in cli_env, f"Dockerfile: {v} is not read by the CLI")
di = (root / ".dockerignore").read_text().split()
need("target/" in di and ".git/" in di, ".dockerignore: target/ and .git/")

# compose
c = yaml.safe_load((root / "docker/compose.yaml").read_text())
svc = c["services"]["quadmesh"]
need(svc.get("read_only") is True, "compose: read_only")
need(str(svc.get("user", "")).startswith("10001"), "compose: user 10001")
lim = svc["deploy"]["resources"]["limits"]
need("cpus" in lim and "memory" in lim, "compose: CPU and memory limits")
need(svc["healthcheck"]["test"] == ["CMD", "quadmesh", "health"], "compose: healthcheck")
need(any(str(p).endswith("8080") for p in svc["ports"]), "compose: port 8080")
for v in svc.get("environment", {}):
    need(v in cli_env, f"compose: {v} is not read by the CLI")

# k8s
dep = yaml.safe_load((root / "docker/k8s/deployment.yaml").read_text())
pod = dep["spec"]["template"]["spec"]
ctr = pod["containers"][0]
sc = ctr["securityContext"]
need(sc.get("readOnlyRootFilesystem") is True, "deployment: readOnlyRootFilesystem")
need(sc.get("runAsNonRoot") is True and pod["securityContext"].get("runAsNonRoot") is True, "deployment: runAsNonRoot")
need(pod["securityContext"].get("runAsUser") == 10001, "deployment: runAsUser 10001")
res = ctr["resources"]
need(all(k in res["limits"] for k in ("cpu", "memory")), "deployment: CPU and memory limits")
need(all(k in res["requests"] for k in ("cpu", "memory")), "deployment: CPU and memory requests")
need(ctr["livenessProbe"]["httpGet"]["path"] == "/healthz", "deployment: liveness on /healthz")
need(ctr["readinessProbe"]["httpGet"]["path"] == "/readyz", "deployment: readiness on /readyz")
for probe in ("livenessProbe", "readinessProbe", "startupProbe"):
    if probe in ctr:
        need(ctr[probe]["httpGet"]["path"] in spec_paths, f"deployment: {probe} path not in the spec")
need(any(p["containerPort"] == 8080 for p in ctr["ports"]), "deployment: containerPort 8080")
env = {e["name"]: e.get("value") for e in ctr.get("env", [])}
for v in env:
    need(v in cli_env, f"deployment: {v} is not read by the CLI")
max_deadline_s = int(env.get("QUADMESH_MAX_DEADLINE_MS", "300000")) / 1000
need(pod["terminationGracePeriodSeconds"] > max_deadline_s,
     f"deployment: terminationGracePeriodSeconds {pod['terminationGracePeriodSeconds']} <= max deadline {max_deadline_s} s")
svc = yaml.safe_load((root / "docker/k8s/service.yaml").read_text())
need(svc["kind"] == "Service" and svc["spec"]["selector"] == dep["spec"]["selector"]["matchLabels"],
     "service: selects the deployment's pods")
hpa = yaml.safe_load((root / "docker/k8s/hpa.yaml").read_text())
need(hpa["apiVersion"] == "autoscaling/v2" and hpa["kind"] == "HorizontalPodAutoscaler", "hpa: autoscaling/v2")
need(hpa["spec"]["scaleTargetRef"]["name"] == dep["metadata"]["name"], "hpa: targets the deployment")
need(any(m["type"] == "Resource" and m["resource"]["name"] == "cpu" for m in hpa["spec"]["metrics"]), "hpa: CPU metric")

if errors:
    print("container manifests: FAILED")
    for e in errors:
        print("  -", e)
    sys.exit(1)
print("container manifests: 1 Dockerfile, 1 compose file, 3 k8s manifests checked")

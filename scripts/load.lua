-- wrk script for scripts/load.sh: POST /quadmesh with a round-robin mix of the shared shapes (each thread starts
-- at a different shape), counting answers by status and 503s that lack Retry-After.
-- Reads the list of body files from QM_BODIES (one path a line); writes its summary to QM_OUT.

local threads = {}
function setup(thread)
  thread:set("id", #threads)
  table.insert(threads, thread)
end

local bodies = {}
local n = 0
statuses = {}
no_retry_after = 0

function init(args)
  for path in io.lines(os.getenv("QM_BODIES")) do
    local f = assert(io.open(path, "rb"))
    table.insert(bodies, f:read("*a"))
    f:close()
  end
  n = (id * 7) % #bodies
end

function request()
  n = n % #bodies + 1
  return wrk.format("POST", "/quadmesh", { ["Content-Type"] = "application/json" }, bodies[n])
end

function response(status, headers, body)
  statuses[status] = (statuses[status] or 0) + 1
  if status == 503 and headers["Retry-After"] == nil and headers["retry-after"] == nil then
    no_retry_after = no_retry_after + 1
  end
end

function done(summary, latency, requests)
  local agg = {}
  local bad = 0
  for _, t in ipairs(threads) do
    for s, c in pairs(t:get("statuses")) do
      agg[s] = (agg[s] or 0) + c
    end
    bad = bad + t:get("no_retry_after")
  end
  local out = assert(io.open(os.getenv("QM_OUT"), "w"))
  out:write(string.format("duration_s %.3f\n", summary.duration / 1e6))
  out:write(string.format("requests %d\n", summary.requests))
  for s, c in pairs(agg) do
    out:write(string.format("status %d %d\n", s, c))
  end
  out:write(string.format("no_retry_after %d\n", bad))
  local e = summary.errors
  out:write(string.format("socket_errors %d %d %d %d\n", e.connect, e.read, e.write, e.timeout))
  for _, p in ipairs({ 50, 95, 99 }) do
    out:write(string.format("p%d_ms %.2f\n", p, latency:percentile(p) / 1000))
  end
  out:write(string.format("max_ms %.2f\n", latency.max / 1000))
  out:close()
end

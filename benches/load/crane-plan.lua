-- wrk script: POST the Chapter 7 test-1 plan request (run from the repository root).
-- wrk -t2 -c4 -d20s -s benches/load/crane-plan.lua http://127.0.0.1:8080/v1/crane/plan
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
local f = assert(io.open("examples/crane-plan-test1-circle-8s.json", "r"))
wrk.body = f:read("*a")
f:close()

function done(summary, latency, requests)
  io.write(string.format("non-2xx or errors: %d\n", summary.errors.status + summary.errors.connect
    + summary.errors.read + summary.errors.write + summary.errors.timeout))
end

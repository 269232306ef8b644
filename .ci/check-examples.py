"""Every request in examples/ through `tiptrack run`; its JSON response must validate against the
200 response schema that openapi/openapi.json publishes for that operation (JSON Schema 2020-12,
as OpenAPI 3.1 says). The operation is the longest `/v1/...` path whose name, with `/` as `-`,
starts the file name.

Usage: python check-examples.py BIN   (run from the repository root, with `jsonschema` installed)
"""

import json
import pathlib
import subprocess
import sys

import jsonschema

# Examples whose operation's published 200 schema is known to be wrong; their failures are reported but do
# not fail the check. Remove an entry as soon as it passes: the script fails when a known failure
# no longer happens.
KNOWN: set[str] = set()


def main() -> int:
    binary = sys.argv[1]
    doc = json.loads(pathlib.Path("openapi/openapi.json").read_text())
    paths = sorted(
        (p for p in doc["paths"] if p.startswith("/v1/") and "post" in doc["paths"][p]),
        key=len,
        reverse=True,
    )
    failures, known, checked = [], [], 0
    for example in sorted(pathlib.Path("examples").glob("*.json")):
        stem = example.stem + "-"
        path = next((p for p in paths if stem.startswith(p[4:].replace("/", "-") + "-")), None)
        if path is None:
            failures.append(f"{example.name}: no operation matches its name")
            continue
        out = subprocess.run(
            [binary, "run", path[4:], str(example)], capture_output=True, timeout=120
        )
        if out.returncode != 0:
            failures.append(f"{example.name}: tiptrack run {path[4:]} exited {out.returncode}")
            continue
        schema = doc["paths"][path]["post"]["responses"]["200"]["content"]["application/json"][
            "schema"
        ]
        root = {"allOf": [schema], "components": doc["components"]}
        errors = list(jsonschema.Draft202012Validator(root).iter_errors(json.loads(out.stdout)))
        checked += 1
        if errors:
            first = errors[0]
            where = "/" + "/".join(str(x) for x in first.absolute_path)
            line = f"{example.name} ({path}): {len(errors)} violation(s), first at {where}: {first.message[:200]}"
            (known if example.name in KNOWN else failures).append(line)
        elif example.name in KNOWN:
            failures.append(f"{example.name} ({path}) now conforms: remove it from KNOWN")
    for line in known:
        print("known:", line)
    for line in failures:
        print("FAIL:", line)
    print(f"{checked} example responses checked against their published schema; "
          f"{len(failures)} failed, {len(known)} known")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

"""Opens a chanmix study workspace with the real signac package and checks
that it is a valid signac project: every job's directory is named by
signac's own id of its state point, every point is found by its values,
and signac's integrity check passes. Prints {id: statepoint} as JSON."""
import json
import sys

import signac
from signac.job import calc_id

root = sys.argv[1]
project = signac.get_project(root)
project.check()
found = {}
for job in project:
    sp = job.statepoint()
    assert calc_id(sp) == job.id, (job.id, sp)
    matches = [j.id for j in project.find_jobs(sp)]
    assert matches == [job.id], (sp, matches)
    # Dotted filters reach nested keys (physics.contacts), as users write them.
    flat = {}
    def walk(prefix, d):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                walk(key, v)
            else:
                flat[key] = v
    walk("", sp)
    assert [j.id for j in project.find_jobs(flat)] == [job.id], flat
    found[job.id] = sp
print(json.dumps({"count": len(project), "jobs": found}, sort_keys=True))

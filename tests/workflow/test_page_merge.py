#!/usr/bin/python3
"""stationarity.py's --merge (also window_experiment.py's): a run's new rows replace its old
ones or are added in run order; every other run's rows, the page's text before and after the
table and the header stay as they were (ctest workflow_page_merge)."""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "workflow", "scripts"))
import stationarity as S  # noqa: E402

OLD = ["# Title", "", "text", "", "| run | window | x |", "|---|---|---|",
       "| a__fast | 1-2 | 1.0 |", "| | | 1.1 |",
       "| c__fast | 1-2 | 3.0 |", "| | | 3.1 |", "", "Figures: `old.png`."]
NEW = ["# Title, regenerated", "", "other text", "", "| run | window | x |", "|---|---|---|",
       "| c__fast | 1-9 | 3.5 |", "| | | 3.6 |", "| | | 3.7 |",
       "| b__fast | 1-4 | 2.0 |", "| | | 2.1 |"]
WANT = ["# Title", "", "text", "", "| run | window | x |", "|---|---|---|",
        "| a__fast | 1-2 | 1.0 |", "| | | 1.1 |",
        "| b__fast | 1-4 | 2.0 |", "| | | 2.1 |",
        "| c__fast | 1-9 | 3.5 |", "| | | 3.6 |", "| | | 3.7 |", "", "Figures: `old.png`."]


def main():
    failures = []
    got = S.merge_table(OLD, NEW)
    if got != WANT:
        failures.append("merged page:\n" + "\n".join(got))
    if S.merge_table(OLD, OLD) != OLD:
        failures.append("merging a page into itself changed it")
    # Through write_table, as the scripts call it: the file on disk is the merged page.
    path = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"page_merge_{os.getpid()}.md")
    with open(path, "w") as f:
        f.write("\n".join(OLD) + "\n")
    S.write_table(path, NEW, merge=True)
    with open(path) as f:
        on_disk = f.read()
    os.remove(path)
    if on_disk != "\n".join(WANT) + "\n":
        failures.append("write_table(merge=True) wrote:\n" + on_disk)
    for f in failures:
        print("FAIL:", f)
    if not failures:
        print("ok: merged rows replaced, added and sorted; the rest of the page kept")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

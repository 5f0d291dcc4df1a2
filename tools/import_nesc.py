"""Copy the NESC 6-DOF check-case reference data into the package, with its provenance.

Source: NASA/TM-2015-218675 (Murri, Jackson, Shelton et al., NESC 2015) reference time
histories as published in `nasa/simupy-flight` (`NESC_data/`, commit
70754e6916afc206e8c0abb386d1a9c98bf8f561), a subset laid out in the project's shared
`checkcases/` folder. The values are unchanged; only rows are thinned to the common 0.1 s
cadence (SIM 05 is tabulated every 0.01 s) and the duplicated trailing column of SIM 05 is
dropped. Written as gzip-compressed CSV to launchjax/data/nesc/.

Usage: python tools/import_nesc.py [../shared/checkcases]
"""

import csv
import gzip
import hashlib
import pathlib
import sys

SRC = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/checkcases")
DST = pathlib.Path(__file__).resolve().parents[1] / "launchjax" / "data" / "nesc"


def main() -> None:
    DST.mkdir(parents=True, exist_ok=True)
    sums = []
    for path in sorted(SRC.glob("Atmos_*/*.csv")):
        rows = list(csv.reader(path.open()))
        header = [h for h in rows[0] if h]
        seen, keep = set(), []
        for i, name in enumerate(header):
            if name not in seen:
                seen.add(name)
                keep.append(i)
        out_rows = [[header[i] for i in keep]]
        for row in rows[1:]:
            if not row or not row[0].strip():
                continue
            t = float(row[0])
            if abs(t * 10 - round(t * 10)) > 1e-4:  # SIM 05 times are float32
                continue
            out_rows.append([row[i] for i in keep])
        out = DST / (path.stem + ".csv.gz")
        with gzip.open(out, "wt", newline="") as f:
            csv.writer(f).writerows(out_rows)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        sums.append(f"{digest}  {path.parent.name}/{path.name}")
        print(out.name, len(out_rows) - 1, "rows")
    (DST / "SOURCE_SHA256SUMS").write_text("\n".join(sums) + "\n")


if __name__ == "__main__":
    main()

"""Write the bearing-seat sample's inputs: the part as STEP (gmsh's OpenCASCADE kernel) and a
synthetic stereo pair of the part's ArUco markers with the rig's calibration (ground truth:
TRUE_POSE). Deterministic: the same files every time.

Run: python make_inputs.py   (the sample's Makefile does it when the files are missing)
"""

from pathlib import Path

import cv2
import gmsh
import numpy as np

from robot.poses import pose_matrix
from vision.synthetic import marker_patches, render, stereo_rig

HERE = Path(__file__).resolve().parent
#: where the part really is on the table (robot frame: mm, deg); the job must find it from the images
TRUE_POSE = (30.0, -1450.0, 935.0, 90.0, 0.0, 0.0)  # on the riser of cell.toml (z = 935)
#: marker centres in the part frame (base face centre at the origin, mm): on the plate, the wall's top
#: and the boss's top (five, not all in one plane)
MARKERS = {
    1: (-60.0, -35.0, 15.0),
    2: (60.0, -35.0, 15.0),
    3: (-60.0, 40.0, 95.0),
    4: (60.0, 40.0, 95.0),
    5: (0.0, 5.0, 90.0),
}


def write_step(path: Path) -> None:
    """Plate 160 x 100 x 15, wall 160 x 20 x 80 at its back, a horizontal boss r 25 on the wall (its
    underside 25 mm above the plate: room for the laser head when the boss is built sideways)."""
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("bearing_seat")
        occ = gmsh.model.occ
        plate = occ.addBox(-80, -50, 0, 160, 100, 15)
        wall = occ.addBox(-80, 30, 15, 160, 20, 80)
        boss = occ.addCylinder(0, -10, 65, 0, 40.5, 0, 25)
        occ.fuse([(3, plate)], [(3, wall), (3, boss)])
        occ.synchronize()
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    # OCC stamps the write time into the header: fix it, so the file is the same every time
    text = path.read_text()
    start = text.index("FILE_NAME(")
    stamp = text.index("'", text.index("'", start) + 1)
    a = text.index("'", stamp + 1)
    b = text.index("'", a + 1)
    path.write_text(text[: a + 1] + "2026-01-01T00:00:00" + text[b:])


def main() -> None:
    write_step(HERE / "bearing_seat.step")
    calib, T1, T2 = stereo_rig(centre=TRUE_POSE[:2] + (TRUE_POSE[2] + 60.0,))
    T = pose_matrix(np.asarray(TRUE_POSE))[0]
    patches = marker_patches({k: np.asarray(v) for k, v in MARKERS.items()}, T, size_mm=30.0)
    cv2.imwrite(str(HERE / "left.png"), render(calib.K1, T1, calib.image_size, patches, seed=11))
    cv2.imwrite(str(HERE / "right.png"), render(calib.K2, T2, calib.image_size, patches, seed=12))
    calib.to_json(HERE / "stereo.json")
    (HERE / "markers.csv").write_text(
        "id,x_mm,y_mm,z_mm\n" + "".join(f"{k},{x:g},{y:g},{z:g}\n" for k, (x, y, z) in MARKERS.items())
    )


if __name__ == "__main__":
    main()

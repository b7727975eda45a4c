#!/usr/bin/env python3
"""Plan request bodies from a generated data set (olivia sim generate), for wrk.

  make_bodies.py DATASET_DIR OUT_DIR [N]

Writes OUT_DIR/body-NNN.json: {"image": base64 PNG, "lidar": {"format": "pcd", "data":
base64 PCD}, "goal": {...}, "robot_id": "bench", "store": false} from the first N
frames of DATASET_DIR/manifest.jsonl, the same request as multipart/form-data in
OUT_DIR/body-NNN.multipart (binary image and PCD parts, boundary BOUNDARY below), and OUT_DIR/captions.jsonl with the frames'
long and short captions (for the llu_update phase).

The image's type and the LiDAR format follow the file names: .png or .jpg/.jpeg;
.pcd, or .f32 for float32 xyz triples ("xyz_f32", as build/*/bench/make_frames writes
real-size camera frames: a manifest without captions adds none to captions.jsonl).
"""
import base64
import json
import os
import sys

BOUNDARY = "olivia-bench-boundary-7e1f"


IMAGE_TYPES = {".png": ("image/png", "frame.png"), ".jpg": ("image/jpeg", "frame.jpg"),
               ".jpeg": ("image/jpeg", "frame.jpg")}
LIDAR_FORMATS = {".pcd": ("pcd", "scan.pcd"), ".f32": ("xyz_f32", "scan.f32")}


def kind_of(path: str, table: dict, what: str):
    ext = os.path.splitext(path)[1].lower()
    if ext not in table:
        sys.exit("%s %s: not one of %s" % (what, path, ", ".join(sorted(table))))
    return table[ext]


def multipart(image: bytes, lidar: bytes, goal: dict, image_type=IMAGE_TYPES[".png"],
              lidar_format=LIDAR_FORMATS[".pcd"]) -> bytes:
    def part(name, content, ctype=None, filename=None):
        head = 'Content-Disposition: form-data; name="%s"' % name
        if filename:
            head += '; filename="%s"' % filename
        if ctype:
            head += "\r\nContent-Type: " + ctype
        return b"--" + BOUNDARY.encode() + b"\r\n" + head.encode() + b"\r\n\r\n" + content + b"\r\n"
    return (part("image", image, image_type[0], image_type[1])
            + part("lidar", lidar, "application/octet-stream", lidar_format[1])
            + part("lidar_format", lidar_format[0].encode()) + part("goal", json.dumps(goal).encode())
            + part("robot_id", b"bench") + part("store", b"false") + b"--" + BOUNDARY.encode() + b"--\r\n")


def main() -> int:
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    src, out = sys.argv[1], sys.argv[2]
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 16
    os.makedirs(out, exist_ok=True)
    written = 0
    with open(os.path.join(src, "manifest.jsonl")) as f, open(os.path.join(out, "captions.jsonl"), "w") as caps:
        for line in f:
            if written == n:
                break
            m = json.loads(line)
            with open(os.path.join(src, m["image"]), "rb") as img:
                image = img.read()
            with open(os.path.join(src, m["lidar"]), "rb") as pcd:
                lidar = pcd.read()
            image_type = kind_of(m["image"], IMAGE_TYPES, "image")
            lidar_format = kind_of(m["lidar"], LIDAR_FORMATS, "lidar")
            gx, gy, gphi = m["goal"]
            body = {"image": base64.b64encode(image).decode(),
                    "lidar": {"format": lidar_format[0], "data": base64.b64encode(lidar).decode()},
                    "goal": {"x": gx, "y": gy, "phi": gphi}, "robot_id": "bench", "store": False}
            with open(os.path.join(out, "body-%03d.json" % written), "w") as b:
                json.dump(body, b)
            with open(os.path.join(out, "body-%03d.multipart" % written), "wb") as b:
                b.write(multipart(image, lidar, body["goal"], image_type, lidar_format))
            if "caption_long" in m:
                caps.write(json.dumps({"image": os.path.join(src, m["image"]), "long": m["caption_long"],
                                       "short": m["caption_short"]}) + "\n")
            written += 1
    print("%d bodies in %s" % (written, out))
    return 0 if written else 1


if __name__ == "__main__":
    sys.exit(main())

"""io.images.decode_image: the one image decoder of the nodes and the offline paths says "no
image" for an empty or garbled buffer; OpenCV itself raises on an empty one."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from surround_reid_ros.pipeline.images import decode_image


def test_a_jpeg_decodes_and_bad_buffers_are_no_image() -> None:
    image = np.zeros((8, 12, 3), np.uint8)
    image[:, 6:] = 200
    jpeg = cv2.imencode(".jpg", image)[1]
    for data in (jpeg.tobytes(), bytearray(jpeg.tobytes()), memoryview(jpeg.tobytes()), jpeg):
        out = decode_image(data)
        assert out is not None and out.shape == (8, 12, 3) and abs(int(out[0, 10, 0]) - 200) < 8
    with pytest.raises(cv2.error):
        cv2.imdecode(np.zeros(0, np.uint8), cv2.IMREAD_COLOR)  # what a node must not pass on
    for bad in (b"", np.zeros(0, np.uint8), b"\xff\xd8 no jpeg", jpeg.tobytes()[:20]):
        assert decode_image(bad) is None


def test_the_size_of_an_image_is_read_from_its_header() -> None:
    from surround_reid_ros.pipeline.images import image_size

    for w, h in ((1280, 720), (320, 180), (1, 1), (3840, 2160)):
        image = np.zeros((h, w, 3), np.uint8)
        assert image_size(cv2.imencode(".jpg", image)[1].tobytes()) == (w, h)
        assert image_size(cv2.imencode(".png", image)[1].tobytes()) == (w, h)
        progressive = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])[1].tobytes()
        assert image_size(progressive) == (w, h)
    for bad in (b"", b"\xff\xd8 no jpeg", b"\x89PNG", b"garbage", b"\xff\xd8\xff", b"\xff\xd8\xff\xe0\x00"):
        assert image_size(bad) is None
    # legal JPEGs the first reader missed (the audit): a fill byte before a marker, and EXIF / ICC
    # segments that put the frame header beyond the first 64 KiB; OpenCV decodes both
    jpeg = cv2.imencode(".jpg", np.zeros((360, 640, 3), np.uint8))[1].tobytes()
    filled = jpeg[:2] + b"\xff\xff" + jpeg[2:]
    icc = jpeg[:2] + (b"\xff\xe2" + (65535).to_bytes(2, "big") + bytes(65533)) * 3 + jpeg[2:]
    for data in (filled, icc):
        assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == (360, 640, 3)
        assert image_size(data) == (640, 360)
        assert image_size(np.frombuffer(data, np.uint8)) == (640, 360)  # a message's data array, as it comes


def test_cut_or_zero_sized_headers_give_no_size_and_exif_orientation_does_not_turn_the_pixels() -> None:
    """A PNG cut inside its header gave (0, 0) or (1280, 2), and the fusion divided by it (the node
    died); an EXIF orientation made OpenCV turn the pixels to 720x1280 while the header, and the
    boxes of the same frame, say 1280x720."""
    import struct

    from surround_reid_ros.pipeline.images import decode_image, image_size

    image = np.zeros((720, 1280, 3), np.uint8)
    image[:10, :20] = 255  # a mark in the top-left corner, to see which way the pixels lie
    png = cv2.imencode(".png", image)[1].tobytes()
    for cut in range(8, 24):
        assert image_size(png[:cut]) is None, cut
    zero = png[:16] + struct.pack(">II", 0, 0) + png[24:]
    assert image_size(zero) is None
    jpeg = cv2.imencode(".jpg", image)[1].tobytes()
    tiff = b"II*\x00" + struct.pack("<I", 8) + struct.pack("<H", 1) + struct.pack("<HHII", 0x0112, 3, 1, 6) \
        + struct.pack("<I", 0)
    exif = jpeg[:2] + b"\xff\xe1" + struct.pack(">H", 2 + 6 + len(tiff)) + b"Exif\x00\x00" + tiff + jpeg[2:]
    assert image_size(exif) == (1280, 720)
    decoded = decode_image(exif)
    assert decoded.shape == (720, 1280, 3) and decoded[:10, :20].mean() > 200  # as the camera took it

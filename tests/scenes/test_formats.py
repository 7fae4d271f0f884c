"""The benchmark file formats, checked against OpenCV's readers and the bytes themselves."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from scenes.formats import (
    KITTI,
    MIDDLEBURY,
    Calibration,
    decode_image,
    decode_kitti_disparity,
    decode_pfm,
    detect_layout,
    encode_image,
    encode_kitti_disparity,
    encode_pfm,
    kitti_calib,
    middlebury_calib,
    parse_kitti_calib,
    parse_middlebury_calib,
    read_pfm,
)

A = np.array([[1.5, np.inf, 3.0, -2.0], [4.0, 5.0, 6.25, 7.0], [8.0, 9.0, 10.0, 1e-7]],
             np.float32)


def test_pfm_bytes_are_the_header_then_rows_bottom_to_top(tmp_path):
    data = encode_pfm(A)
    header = b"Pf\n4 3\n-1.0\n"
    assert data[:len(header)] == header
    body = data[len(header):]
    assert len(body) == A.size * 4
    # The first stored row is the image's last, little-endian float32.
    assert struct.unpack("<4f", body[:16]) == tuple(A[2].tolist())
    assert struct.unpack("<4f", body[-16:]) == tuple(A[0].tolist())
    path = tmp_path / "a.pfm"
    path.write_bytes(data)
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.float32 and np.array_equal(back, A)
    assert np.array_equal(read_pfm(path), A)


def test_pfm_reader_reads_opencv_files_and_big_endian(tmp_path):
    path = tmp_path / "cv.pfm"
    assert cv2.imwrite(str(path), A)
    assert np.array_equal(read_pfm(path), A)
    big = b"Pf\n4 3\n1.0\n" + A[::-1].astype(">f4").tobytes()
    assert np.array_equal(decode_pfm(big), A)
    nan = encode_pfm(np.array([[np.nan, 1.0]]))
    assert np.isposinf(decode_pfm(nan)[0, 0])  # no value is written as inf


@pytest.mark.parametrize("data, match", [
    (b"P5\n4 3\n255\n", "not a PFM"),
    (b"Pf\n4 3\n-1.0\n" + bytes(8), "needs 48"),
    (b"Pf\n0 3\n-1.0\n", "0x3"),
])
def test_pfm_reader_refuses_broken_files_naming_them(data, match):
    with pytest.raises(ValueError, match=match) as info:
        decode_pfm(data, source="x/disp0.pfm")
    assert "x/disp0.pfm" in str(info.value)


def test_kitti_disparity_png_is_disparity_times_256(tmp_path):
    d = np.array([[1.0, 2.5, np.nan, 0.001], [100.123, -3.0, 300.0, 0.0]])
    png, lost = encode_kitti_disparity(d)
    assert png.dtype == np.uint16
    assert png.tolist() == [[256, 640, 0, 1], [25631, 0, 0, 0]]  # 100.123*256 = 25631.5
    assert lost == 1  # 300 px does not fit in 16 bits
    path = tmp_path / "000000_10.png"
    assert cv2.imwrite(str(path), png)
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16 and np.array_equal(back, png)
    decoded = decode_kitti_disparity(back)
    assert decoded[0, 1] == 2.5 and np.isnan(decoded[0, 2]) and np.isnan(decoded[1, 1])
    valid = np.array([[True, False, True, True], [True, True, True, True]])
    assert encode_kitti_disparity(d, valid)[0][0, 1] == 0
    with pytest.raises(ValueError, match="16-bit"):
        decode_kitti_disparity(png.astype(np.uint8))


def test_images_are_gamma_encoded_8_bit():
    x = np.array([[0.0, 0.2, 0.5, 1.0, 1.3]], np.float32)
    u8 = encode_image(x)
    assert u8.tolist() == [[0, 123, 186, 255, 255]]  # 255 * 0.2 ** (1 / 2.2) = 122.7
    assert np.allclose(decode_image(u8), np.clip(x, 0, 1), atol=0.01)
    grid = np.linspace(0, 1, 256, dtype=np.float32)[None]
    assert np.array_equal(encode_image(decode_image(encode_image(grid))), encode_image(grid))


CAL = Calibration(fx=994.978, fy=994.978, cx=311.193, cy=254.877, cx_right=342.279,
                  baseline_m=0.193001, width=741, height=500, ndisp=64, vmin=7, vmax=60)


def test_middlebury_calib_round_trips_and_has_the_format_keys():
    text = middlebury_calib(CAL)
    assert text.splitlines()[:4] == ["cam0=[994.978 0 311.193; 0 994.978 254.877; 0 0 1]",
                                     "cam1=[994.978 0 342.279; 0 994.978 254.877; 0 0 1]",
                                     f"doffs={342.279 - 311.193!r}", "baseline=193.001"]
    assert {line.split("=")[0] for line in text.splitlines()} == {
        "cam0", "cam1", "doffs", "baseline", "width", "height", "ndisp", "isint", "vmin",
        "vmax"}
    back = parse_middlebury_calib(text)
    assert back == CAL
    with pytest.raises(ValueError, match="lacks the key 'baseline'"):
        parse_middlebury_calib(text.replace("baseline", "base"), source="c.txt")


def test_kitti_calib_round_trips_the_rectified_projections():
    text = kitti_calib(CAL)
    keys = dict(line.split(": ") for line in text.splitlines())
    p3 = np.array(keys["P_rect_03"].split(), float).reshape(3, 4)
    assert p3[0, 3] == pytest.approx(-994.978 * 0.193001, abs=1e-12)
    back = parse_kitti_calib(text)
    assert back.fx == CAL.fx and back.cx_right == CAL.cx_right
    assert back.baseline_m == pytest.approx(CAL.baseline_m, rel=1e-15)
    assert (back.width, back.height) == (741, 500)
    with pytest.raises(ValueError, match="P_rect_03"):
        parse_kitti_calib(text.replace("P_rect_03", "P3"))


def test_range_from_disparity_adds_doffs():
    d = np.full((500, 741), 20.0)
    r = CAL.range_from_disparity(d)
    z = 994.978 * 0.193001 / (20.0 + 31.086)
    ray = np.sqrt(1 + (0.193 / 994.978) ** 2 + (0.877 / 994.978) ** 2)  # pixel (311, 254)
    assert r[254, 311] == pytest.approx(z * ray, rel=1e-12)
    assert np.isnan(CAL.range_from_disparity(np.full((500, 741), -40.0))).all()


def test_layouts_name_and_find_frames(tmp_path):
    assert MIDDLEBURY.path("disparity", "a") == "a/disp0.pfm"
    assert KITTI.path("disparity_noc", "000003") == "disp_noc_0/000003_10.png"
    assert KITTI.result_path("000003") == "disp_0/000003_10.png"
    (tmp_path / "m" / "b").mkdir(parents=True)
    (tmp_path / "m" / "b" / "im0.png").write_bytes(b"")
    assert detect_layout(tmp_path / "m") is MIDDLEBURY
    assert MIDDLEBURY.frame_names(tmp_path / "m") == ["b"]
    (tmp_path / "k" / "image_2").mkdir(parents=True)
    for n in ("000001", "000000"):
        (tmp_path / "k" / "image_2" / f"{n}_10.png").write_bytes(b"")
    assert detect_layout(tmp_path / "k") is KITTI
    assert KITTI.frame_names(tmp_path / "k") == ["000000", "000001"]
    with pytest.raises(ValueError, match="neither layout"):
        detect_layout(tmp_path)

#!/usr/bin/env python3
"""Times one edit in the real window: runs CMD (the key press that starts a
solve), then polls a small region of the screen (the status bar's first
word) every 10 ms through libX11 until it has changed and come back to how
it looked before CMD. A screen grab by ImageMagick costs a process and a
full-screen copy a poll (~0.1 s of a core); this costs a fraction of a
millisecond, so the timed solve keeps both cores.

usage: status_probe.py X Y W H CMD...   (prints "seconds=…", or why not)
"""
import ctypes
import subprocess
import sys
import time


def main():
    if len(sys.argv) < 6:
        sys.exit(__doc__)
    x, y, w, h = (int(v) for v in sys.argv[1:5])
    cmd = sys.argv[5:]
    x11 = ctypes.CDLL("libX11.so.6")
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XGetImage.restype = ctypes.c_void_p
    x11.XGetImage.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_ulong, ctypes.c_int]
    x11.XGetPixel.restype = ctypes.c_ulong
    x11.XGetPixel.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    x11.XDestroyImage.argtypes = [ctypes.c_void_p]
    display = x11.XOpenDisplay(None)
    if not display:
        sys.exit("status_probe: cannot open the X display (is DISPLAY set?)")
    root = x11.XDefaultRootWindow(display)
    all_planes, z_pixmap = 0xFFFFFFFF, 2

    def grab():
        img = x11.XGetImage(display, root, x, y, w, h, all_planes, z_pixmap)
        if not img:
            sys.exit(f"status_probe: cannot read the region {w}x{h}+{x}+{y}")
        px = tuple(x11.XGetPixel(img, i, j) for j in range(h) for i in range(w))
        x11.XDestroyImage(img)
        return px

    before = grab()
    subprocess.run(cmd, check=True)
    start = time.monotonic()
    busy = False
    while time.monotonic() - start < 60.0:
        if grab() != before:
            busy = True
        elif busy:
            print(f"seconds={time.monotonic() - start:.3f}")
            return
        time.sleep(0.01)
    print("the region never changed and came back within 60 s" if busy else "the region never changed: no solve seen")
    sys.exit(1)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Writes the window layout ("QMainWindow State" and "Window Geometry") of config/adaptive_mvs.rviz.

rviz restores its docks from Qt's QMainWindow::saveState(), keyed by each dock's object name,
which rviz sets to the panel's or display's name. This script lays out a main window with docks
of the same names and writes its state into the .rviz file, so that the layout is made by Qt,
not edited by hand:
  - the 3D view (the central widget) holds most of the window;
  - left: Displays, with Views as a tab behind it, as narrow as rviz lets it be (about 340
    pixels: the panel's buttons); the arrow at its edge hides it;
  - right: the Depth image over the Confidence image, about a 320x256 image wide each;
  - bottom: Time, one line.

  /usr/bin/python3 scripts/rviz_layout.py [config/adaptive_mvs.rviz] [--width 1366 --height 768]

Needs PyQt5 (Debian: python3-pyqt5) and a display (xvfb-run is enough); only to change the
layout, not to run the package.
"""
import argparse
import os
import sys
import tempfile

from PyQt5 import QtCore, QtWidgets


def layout_state(width, height):
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    win = QtWidgets.QMainWindow()
    win.setCentralWidget(QtWidgets.QWidget())
    win.resize(width, height)
    docks = {}
    for name, area in [("Displays", QtCore.Qt.LeftDockWidgetArea),
                       ("Views", QtCore.Qt.LeftDockWidgetArea),
                       ("Depth", QtCore.Qt.RightDockWidgetArea),
                       ("Confidence", QtCore.Qt.RightDockWidgetArea),
                       ("Time", QtCore.Qt.BottomDockWidgetArea)]:
        d = QtWidgets.QDockWidget(name, win)
        d.setObjectName(name)  # what saveState() keys the dock by, as rviz does
        d.setWidget(QtWidgets.QWidget())
        win.addDockWidget(area, d)
        docks[name] = d
    win.tabifyDockWidget(docks["Displays"], docks["Views"])
    docks["Displays"].raise_()
    win.splitDockWidget(docks["Depth"], docks["Confidence"], QtCore.Qt.Vertical)
    win.show()
    app.processEvents()
    side = max(240, width // 6)  # Displays: the tree's names and values
    images = max(260, width // 5)  # Depth and Confidence
    win.resizeDocks([docks["Displays"], docks["Depth"]], [side, images], QtCore.Qt.Horizontal)
    win.resizeDocks([docks["Time"]], [40], QtCore.Qt.Vertical)
    app.processEvents()
    return bytes(win.saveState().toHex()).decode().upper()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("config", nargs="?", default=os.path.join(here, "..", "config", "adaptive_mvs.rviz"))
    ap.add_argument("--width", type=int, default=1366)
    ap.add_argument("--height", type=int, default=768)
    a = ap.parse_args()
    state = layout_state(a.width, a.height)
    with open(a.config) as f:
        text = f.read()
    if "\nWindow Geometry:" not in text:
        sys.exit(f"{a.config}: no 'Window Geometry:' section; is this an rviz configuration?")
    head = text[:text.index("\nWindow Geometry:") + 1]
    geometry = (
        "Window Geometry:\n"
        "  Confidence:\n    collapsed: false\n"
        "  Depth:\n    collapsed: false\n"
        "  Displays:\n    collapsed: false\n"
        f"  Height: {a.height}\n"
        "  Hide Left Dock: false\n"
        "  Hide Right Dock: false\n"
        f"  QMainWindow State: {state}\n"
        "  Time:\n    collapsed: false\n"
        "  Views:\n    collapsed: false\n"
        f"  Width: {a.width}\n"
        "  X: 0\n"
        "  Y: 0\n")
    out = head + geometry
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(a.config)), suffix=".rviz")
    with os.fdopen(fd, "w") as f:
        f.write(out)
    os.replace(tmp, a.config)
    print(f"{a.config}: laid out for {a.width}x{a.height}")


if __name__ == "__main__":
    main()

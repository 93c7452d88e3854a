# A ParaView picture of a run, made from its XDMF index alone (snapshots.xmf), headless:
#   pvbatch scripts/paraview_screenshot.py RUN_DIR OUT.png [TIME_S]
# The grains of the half y < 0 of the hopper are drawn as spheres of their radius, coloured by
# speed, at the snapshot nearest TIME_S (default: the last), seen from the cut. Needs an X
# server: on a headless machine run it under xvfb-run -a (Debian's xvfb). What a user gets
# by opening RUN_DIR/snapshots.xmf in ParaView and adding a Clip and a Glyph filter.
import sys

from paraview.simple import (Clip, ColorBy, GetActiveViewOrCreate, GetScalarBar, Glyph,
                             SaveScreenshot, Show, Text, XDMFReader)

run, out = sys.argv[1], sys.argv[2]
reader = XDMFReader(FileNames=[run + "/snapshots.xmf"])
reader.UpdatePipelineInformation()
times = list(reader.TimestepValues)
want = float(sys.argv[3]) if len(sys.argv) > 3 else times[-1]
t = min(times, key=lambda x: abs(x - want))

view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [900, 1100]
view.ViewTime = t
view.OrientationAxesVisibility = 0
if hasattr(view, "UseColorPaletteForBackground"):
    view.UseColorPaletteForBackground = 0
view.Background = [1, 1, 1]
half = Clip(Input=reader)
half.ClipType = "Plane"
half.ClipType.Origin = [0, 0, 0]
half.ClipType.Normal = [0, 1, 0]  # keeps y <= 0
spheres = Glyph(Input=half, GlyphType="Sphere")
spheres.ScaleArray = ["POINTS", "radius"]
spheres.ScaleFactor = 2.0  # the sphere source has diameter 1
spheres.GlyphMode = "All Points"
spheres.GlyphType.ThetaResolution = 12
spheres.GlyphType.PhiResolution = 12
shown = Show(spheres, view)
ColorBy(shown, ("POINTS", "velocity", "Magnitude"))
shown.LookupTable.RescaleTransferFunction(0.0, 0.5)
shown.SetScalarBarVisibility(view, True)
bar = GetScalarBar(shown.LookupTable, view)
bar.Title = "speed"
bar.ComponentTitle = "(m/s)"
bar.TitleColor = bar.LabelColor = [0, 0, 0]
label = Text(Text="%s\nt = %.3f s, speed (m/s)" % (run.rstrip("/").split("/")[-1], t))
lab = Show(label, view)
lab.Color = [0, 0, 0]
lab.FontSize = 14
view.CameraPosition = [0, 1.2, 0.25]  # looking at the cut face
view.CameraFocalPoint = [0, 0, 0.17]
view.CameraViewUp = [0, 0, 1]
view.ResetCamera()
SaveScreenshot(out, view, ImageResolution=[900, 1100])
print("wrote", out, "at t =", t)

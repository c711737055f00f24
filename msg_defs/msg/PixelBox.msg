# Axis-aligned box in image pixels (x right, y down), corners inclusive of the
# covered area: x_min <= x_max, y_min <= y_max, origin at the top-left pixel's
# top-left corner.
float32 x_min
float32 y_min
float32 x_max
float32 y_max

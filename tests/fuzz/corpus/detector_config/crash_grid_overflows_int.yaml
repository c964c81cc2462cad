grid: {x_min: -48000.0, x_max: 48000.0, y_min: -48000.0, y_max: 48000.0}

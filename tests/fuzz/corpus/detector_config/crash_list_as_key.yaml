grid: {x_min: -12.8, x_max: 12.8, y_min: -6.4, y_max: 6.4, pillar_size: 0.8}
network: {layers: [1, 2], [1, 2], channels: [8, 16], upsample_chknnels: 8}
anchors: {size: [4.5, 2.0, 1.6], ya!ws: [0.090.0]}

# Temporal initial predictor: VideoPose3D's dilated temporal convolutions (docs/temporal.md#temporal-predictor),
# fed data.window frames of 2D; 8,552,496 parameters with these defaults (receptive field 27; VideoPose3D reports 8.56M). Every key but `name` is
# an argument of drpose.models.tcn.TemporalConvNet. Use with data.window=27 (or 81 with filter_widths [3, 3, 3, 3]).
name: tcn
filter_widths: [3, 3, 3]   # receptive field = their product: 27 frames; [3, 3, 3, 3]: 81
channels: 1024
dropout: 0.25
causal: ${oc.select:data.causal,false}   # follows data.causal: the window's last frame is predicted

"""Table-top recognition: describe each segmented object standing on the support plane
(upright box, best primitive) and recognize it among upright models, as ORK's tabletop."""

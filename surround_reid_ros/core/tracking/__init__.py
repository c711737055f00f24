"""Single-camera re-ID: SiamRPN++ pieces (backbone, neck, head, anchors), the tracking step,
and the paper's quality evaluation mechanism (IoU_R, C_R, template update, occlusion)."""

# One colour block a Pixy2 reported (its getBlocks answer).
uint8 signature
uint16 x_px
uint16 y_px
uint16 width_px
uint16 height_px
int16 angle_deg
uint8 index
uint8 age

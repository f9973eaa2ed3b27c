"""Planning: constraint rows, the position QP, orientation, upsampling, the Plan."""

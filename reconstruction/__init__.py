"""Photos or scan -> metric point cloud -> cropped arm -> ellipse stack E."""

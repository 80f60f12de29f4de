"""The powertrain model: parameters, component physics, table lookup, kernel layout and the kernel."""

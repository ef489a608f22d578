//! meshstyle-viewer: the interactive egui preview of meshstyle (cargo feature `viewer` of the
//! binary). It will show the mesh as it is being stylized; it is not built yet.

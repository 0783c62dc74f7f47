// A stable, distinct colour per cluster id (seed Fig. 3.2), the twin of
// `render::raster::cluster_color`: a 32-bit integer hash (Wellons' lowbias32) gives three
// bytes, each mapped to [0.15, 1].
uint cluster_hash(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

vec3 cluster_color(uint id) {
    uint h = cluster_hash(id + 1u);
    vec3 bytes = vec3(float(h & 0xffu), float((h >> 8) & 0xffu), float((h >> 16) & 0xffu));
    return 0.15 + 0.85 * bytes / 255.0;
}

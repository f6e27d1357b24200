// The built-in model (emolink/model/data/paper-v2.emow, id aaa428b1aaae: the
// default, the paper's map with v2 faces) as base64, so a face can be drawn with no
// hub at all; tests check it equals the Python package's file byte for byte. Made
// by scripts/ship_models.py.
export const DEFAULT_ID = "aaa428b1aaae";
export const DEFAULT_WEIGHTS_B64 =
  "RU1PVwICBwwJZXllX3dpZHRoj8J1Pc3MTD4KZXllX2hlaWdodArXIz2PwnU+CXVwcGVyX2xpZAAAwL8AAMA/CWxpZF9hbm" +
  "dsZQAA8MEAAPBBCWxvd2VyX2xpZJqZGcDNzEw/CmJyb3dfaW5uZXLsUTi+zcxMPgpicm93X291dGVy7FE4vs3MTD4LbW91" +
  "dGhfd2lkdGgK16M9zczMPgttb3V0aF9jdXJ2Zc3MTL7NzEw+Cm1vdXRoX29wZW7NzEy+mpmZPgl1cHBlcl9saXCamRm+Ct" +
  "cjPgxub3NlX3dyaW5rbGXNzEy/mpmZPzvhQECsats/rah0P8J8JcCeyjo/CTKbQAg/OsD/zytAxXItvuA1oD9xsRVA/6iz" +
  "vxdsk8AvN+a/553YP3MR/b+2y8m/+auNwEuf7L+EpxBAgNWZwFbohb0h3O293/c+P+x2cL/x5Iw+1k53v5O7sz475Yu+/W" +
  "RQPomMrT6wsgS+xTC8t517az6vfoe9A7HEvlvo8b8mr+0/ZV7Vv4W2hT6Bn5g9PBcZP0dDnzvepue/rhbXOTxhID9a4xU+" +
  "6BmmPmiIgz9GpDhAsYDQP6NvLD+iSyhAQ0QyQOjCvz8aqSk/Fw6QuZbnjT5OQz8/KgSEPkuVur5TRCS/gQvCP76Ivz+Zmc" +
  "m/QxQxvvINjD92af8/joTNNqoRJT/JsiU/O2GKv4hlIMCZ9Gc+uBoMwLZi4D6bupy/DnS9vz85k8Am5EHALOm9ucnaVL57" +
  "dtu+HZnJOpY32D7RiWo+yAyUvux0Hb+p+RM/UPHDPe4vYL78uEO+0ghttmYP6r2ouR49CSD/vvd/4T+e2qjAEF6gP01TPb" +
  "8zReA9HZKgv/wCcL9Qyn0+8CORN31rWr9cV1O+mF9SP0TlSz8Si7C/BIKaP8WK27wJPVK/k9Qdv5mm/71gAjU/5Y/Pvg==";
// The names emolink.js imports the built-in model by (from when it was the seed's,
// paper.emow, 8a8c7e4ed973): the same default model.
export const PAPER_ID = DEFAULT_ID;
export const PAPER_WEIGHTS_B64 = DEFAULT_WEIGHTS_B64;

// The built-in model (emolink/model/data/paper.emow, id 8a8c7e4ed973) as base64, so a face can be
// drawn with no hub at all; tests check it equals the Python package's file byte for byte.
export const PAPER_ID = "8a8c7e4ed973";
export const PAPER_WEIGHTS_B64 =
  "RU1PVwECBwYdzaq/vpkaP53mK8CxE8+/NvseQAlMUkA2TqW/bYDAP0IOtDwVySFABx7Lv01nLcBFz1LAWrOnvw9jMkCz" +
  "Wm+/qtqovTrhBsD1b5pArECMP21AF0AYXIo+BuppPz0CVkCrY2ZAyUdMPvFIvz/HEIc/alrqv3zI4z/jigHAsheyvMsM" +
  "7z7WaJS+Xq6yPPKkvL2EkfI++IyuPwagrT8CrkC/TYfLvxiSmr5ITxdAh+XXvxM2GsBfTSO/M20hwK7TNcBEOJ6+VQah" +
  "P7oRbT4qfh2/DHFzv0Vhh78SMzc+ctHcP6GXmD/2Htm9NDwfQHktDb/n/xy/Q5pmv/2kUsDZSxE/u7UcPlHpiD4dDSPA" +
  "+cYZwF/TTb0=";

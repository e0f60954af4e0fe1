// Read a boxpush .mcap with the official TypeScript MCAP library, the way Foxglove does:
// the indexed reader (summary, chunk and message indexes), zstd chunks, CRCs checked.
//
//   node read.mjs FILE.mcap
//
// Prints one JSON object: {channels: [{topic, schemaName, schemaEncoding, messageEncoding}],
// count, metadata: [names]}, channels in id order. Exits 1 with a message on any error.
import { open } from "node:fs/promises";

import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";

async function main(path) {
  const handle = await open(path, "r");
  try {
    const readable = {
      size: async () => BigInt((await handle.stat()).size),
      read: async (offset, length) => {
        const buffer = new Uint8Array(Number(length));
        await handle.read(buffer, 0, buffer.length, Number(offset));
        return buffer;
      },
    };
    const reader = await McapIndexedReader.Initialize({
      readable,
      decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
    });
    const channels = [...reader.channelsById.values()]
      .sort((a, b) => a.id - b.id)
      .map((channel) => {
        const schema = reader.schemasById.get(channel.schemaId);
        return {
          topic: channel.topic,
          schemaName: schema?.name ?? null,
          schemaEncoding: schema?.encoding ?? null,
          messageEncoding: channel.messageEncoding,
        };
      });
    let count = 0;
    for await (const message of reader.readMessages()) {
      if (!reader.channelsById.has(message.channelId)) {
        throw new Error(`message on unknown channel ${message.channelId}`);
      }
      count += 1;
    }
    const metadata = [];
    for await (const record of reader.readMetadata()) {
      metadata.push(record.name);
    }
    return { channels, count, metadata };
  } finally {
    await handle.close();
  }
}

const path = process.argv[2];
if (!path) {
  console.error("usage: node read.mjs FILE.mcap");
  process.exit(2);
}
main(path).then(
  (result) => console.log(JSON.stringify(result)),
  (error) => {
    console.error(`read.mjs: ${error.stack ?? error}`);
    process.exit(1);
  },
);
